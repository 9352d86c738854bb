"""The wiring parameters on the real firmware ELF in simavr: the ARM interlock and its override.

The simulated robot boots from robot.elf's EEPROM preset (the defaults with the
wiring confirmed; firmware/core/params.h), so it arms at once as before. A
station that sets ``wiring_confirmed`` = 0 plays a robot whose wiring nobody
has checked: ARM is refused with REFUSED_WIRING, and ARM's override argument
arms it anyway. A mounting code outside the table is refused with the field
named. A mounting set wrong for the chip the simulator mounts as the contract
says shows in the firmware's own tilt: the accelerometer angle flips sign.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Iterator

import msgspec
import pytest

from groundstation.design.robot_design import design_for_robot
from groundstation.robot import Wiring, load_robot
from groundstation.robot.firmware_params import params_for_robot, wiring_fields, wiring_of
from groundstation.session_params import check_params_station
from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware
from protocol import messages as msg
from protocol.imu_mount import MOUNTS
from protocol.spec import (
    ARM_ARG_UNCONFIRMED_WIRING,
    PARAM_FIELDS,
    Command,
    CommandStatus,
    Mode,
    ParamSource,
    ParamStatus,
    WiringFlag,
)

from .station import Station

pytestmark = pytest.mark.sim

TILT_DEG = 5.0
_FIELD = {p.name: i for i, p in enumerate(PARAM_FIELDS)}


def _arm(station: Station, arg: float) -> msg.CommandAck:
    station._request += 1
    rid = station._request
    station.send(msg.CommandMsg(request_id=rid, command=int(Command.ARM), arg=arg))
    ack: msg.CommandAck = station.wait_for(
        lambda: next((a for a in station.messages(msg.CommandAck) if a.request_id == rid), None),
        10.0,
    )
    return ack


@pytest.fixture
def ready() -> Iterator[tuple[SimulatedRobot, Station]]:
    robot = SimulatedRobot(
        ensure_firmware(), config=SimConfig(seed=5, tilt_deg=TILT_DEG, hold=True), fast=True
    )
    station = Station(robot, truth_hz=100.0)
    try:
        station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
        yield robot, station
    finally:
        station.close()
        robot.close()


def _params(station: Station) -> msg.Params:
    station._request += 1
    rid = station._request
    station.send(msg.ParamGet(request_id=rid))
    ack: msg.ParamAck = station.wait_for(
        lambda: next((a for a in station.messages(msg.ParamAck) if a.request_id == rid), None),
        10.0,
    )
    return ack.params


def test_the_simulated_robot_boots_confirmed_and_refuses_once_unconfirmed(
    ready: tuple[SimulatedRobot, Station],
) -> None:
    robot, station = ready
    hello = station.messages(msg.Hello)[-1]
    assert hello.param_source == ParamSource.DEFAULTS
    assert hello.param_hash == msg.params_hash(msg.Params.defaults())
    assert _params(station).wiring_confirmed == 1

    unconfirmed = msgspec.structs.replace(msg.Params.defaults(), wiring_confirmed=0)
    assert station.set_params(unconfirmed).status == ParamStatus.OK
    refused = _arm(station, 0.0)
    assert refused.status == CommandStatus.REFUSED_WIRING
    assert refused.mode == Mode.READY
    # Motors stayed off: no duty in any frame since.
    assert all(t.duty_left == 0 and t.duty_right == 0 for t in station.telemetry())

    # The expert override arms the robot as it is wired, and it balances.
    ack = _arm(station, ARM_ARG_UNCONFIRMED_WIRING)
    assert ack.status == CommandStatus.OK
    assert ack.mode == Mode.ARMED
    released = float(robot.wait_event("released", timeout_s=30)["t"])
    station.wait_t(released + 2.0)
    late = [s for s in station.truth if s.t_sim_s > released + 1.0]
    assert late
    assert max(abs(math.degrees(s.phi_rad)) for s in late) < 3.0
    assert station.telemetry()[-1].mode == Mode.ARMED


def test_a_mounting_outside_the_table_is_refused_with_its_field(
    ready: tuple[SimulatedRobot, Station],
) -> None:
    _, station = ready
    before = _params(station)
    bad = msgspec.structs.replace(msg.Params.defaults(), imu_mount=24)
    ack = station.set_params(bad)
    assert ack.status == ParamStatus.OUT_OF_BOUNDS
    assert ack.field == _FIELD["imu_mount"]
    assert ack.params == before  # nothing applied


def test_a_wrong_mounting_mirrors_the_firmwares_tilt(
    ready: tuple[SimulatedRobot, Station],
) -> None:
    # The simulated chip sits as the contract says (standard); telling the firmware it is
    # turned round (x_backward) makes it read robot ax from -chip X: the tilt flips.
    _, station = ready
    right = [t.acc_angle_deg for t in station.telemetry()[-200:]]
    assert sum(right) / len(right) == pytest.approx(TILT_DEG, abs=0.5)
    wrong = msgspec.structs.replace(
        msg.Params.defaults(), **wiring_fields(Wiring(imu_mount="x_backward"))
    )
    assert station.set_params(wrong).status == ParamStatus.OK
    n = len(station.telemetry())
    station.wait_for(lambda: len(station.telemetry()) > n + 300)
    after = [t.acc_angle_deg for t in station.telemetry()[n + 50 :]]
    assert sum(after) / len(after) == pytest.approx(-TILT_DEG, abs=0.5)
    # TELEMETRY's raw axes are the chip's, unchanged by the parameter.
    assert station.telemetry()[-1].ax > 0


def test_the_robot_files_wiring_maps_to_the_parameters_and_back() -> None:
    wiring = Wiring(
        imu_mount="upside_down",
        motor_left_reversed=True,
        encoder_right_reversed=True,
        confirmed=True,
    )
    fields = wiring_fields(wiring)
    assert fields == {
        "imu_mount": 1,
        "wiring_reversed": WiringFlag.MOTOR_LEFT | WiringFlag.ENCODER_RIGHT,
    }
    p = msgspec.structs.replace(msg.Params.defaults(), **fields)
    assert msg.check_params(p)[0] == ParamStatus.OK
    assert wiring_of(p) == wiring
    assert wiring_of(msgspec.structs.replace(p, wiring_confirmed=0)).confirmed is False
    for m in MOUNTS:
        assert wiring_of(msgspec.structs.replace(p, imu_mount=m.code)).imu_mount == m.name


def test_a_robot_files_confirmed_wiring_is_sent_and_an_unconfirmed_one_confirms_nothing() -> None:
    robot = load_robot()
    design = design_for_robot(robot)
    fixed = dataclasses.replace(
        robot, wiring=Wiring(imu_mount="x_backward", motor_left_reversed=True, confirmed=True)
    )
    sent = params_for_robot(fixed, design)
    assert (sent.imu_mount, sent.wiring_reversed, sent.wiring_confirmed) == (
        4,
        WiringFlag.MOTOR_LEFT,
        1,
    )
    # Not brought up: the mounting and reversals as the file says, the confirmation the
    # robot's own (a real robot that booted without an image: 0, ARM stays refused).
    unchecked = dataclasses.replace(fixed, wiring=Wiring(imu_mount="x_backward"))
    real = msgspec.structs.replace(msg.Params.defaults(), wiring_confirmed=0)
    sent = params_for_robot(unchecked, design, base=real)
    assert (sent.imu_mount, sent.wiring_confirmed) == (4, 0)
    # The simulated robot (the defaults' base) is built right and stays confirmed.
    assert params_for_robot(robot, design).wiring_confirmed == 1


@pytest.mark.parametrize(
    ("field", "value", "reason"),
    [
        (
            "imu_mount",
            24,
            "imu_mount = 24 is not a mounting code "
            "(0 standard .. 23 z_backward_y_down, protocol/imu_mount.py)",
        ),
        ("wiring_reversed", 16, "wiring_reversed = 16 is outside [0, 15]"),
        ("wiring_confirmed", 2, "wiring_confirmed = 2 is outside [0, 1]"),
        ("excite_amp_n", 5.0, "excite_amp_n = 5.0 is outside [0, 3] N"),
        ("wheel_speed_max_mps", 0.0, "wheel_speed_max_mps = 0.0 is outside [0.1, 20] m/s"),
    ],
)
def test_the_station_refuses_a_bad_wiring_or_guard_value_in_one_line(
    field: str, value: float, reason: str
) -> None:
    p = msgspec.structs.replace(msg.Params.defaults(), **{field: value})
    status, name, text = check_params_station(p, model=None, rate_hz=None)
    assert (status, name, text) == (ParamStatus.OUT_OF_BOUNDS, field, reason)
