"""Faults with the real firmware in the simulated robot, through a pluggable pty relay.

- Unplug/replug mid-session while recording: reconnect within 1 s of the port
  returning, parameters re-verified by hash (no reboot), one file with the gap
  in ``/log``, and no frame lost outside the unplugged time.
- A robot reboot (REBOOT command: the firmware's watchdog reset) is detected and
  reported; the desired gains go back only after the user confirms, or at once
  with ``auto_reapply``. The relay sees every frame the station sends.
- A corpus of bad parameter sets through the Session API (nothing leaves the
  station) and as raw frames straight to the firmware (PARAM_ACK statuses),
  while ARMED: nothing applied (HELLO hash unchanged) and the robot balances.
"""

from __future__ import annotations

import math
import struct
import time
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest

from groundstation.errors import DesignError
from groundstation.record import Recorder
from groundstation.session import Session, SessionOptions
from groundstation.sim import SimConfig, SimulatedRobot
from protocol.frame import DELIMITER, build_body, build_frame, seal
from protocol.messages import Hello, Params, ParamSet, params_hash
from protocol.spec import PARAM_FIELDS, Command, Mode, MsgId, ParamStatus

from .helpers import Keeper, read_recording, seq_runs, wait_until
from .relay import PtyRelay

pytestmark = pytest.mark.sim


@pytest.fixture
def sim() -> Iterator[SimulatedRobot]:
    robot = SimulatedRobot(config=SimConfig(seed=5, tilt_deg=2.0))
    try:
        yield robot
    finally:
        robot.close()


@pytest.fixture
def relay(sim: SimulatedRobot, tmp_path: Path) -> Iterator[PtyRelay]:
    r = PtyRelay(sim.port, tmp_path / "ttyROBOT")
    try:
        yield r
    finally:
        r.close()


def start_session(relay: PtyRelay, keeper: Keeper, **options: object) -> Session:
    session = Session(str(relay.link_path), options=SessionOptions(**options))  # type: ignore[arg-type]
    session.add_listener(keeper)
    session.start()
    wait_until(lambda: session.params_state().applied is not None, 5.0, "first PARAM_ACK")
    return session


def test_unplug_replug_reconnects_verifies_and_keeps_recording(
    relay: PtyRelay, tmp_path: Path
) -> None:
    keeper = Keeper()
    path = tmp_path / "run.mcap"
    recorder = Recorder(path, {"firmware_version": "sim"})
    session = Session(str(relay.link_path))
    session.add_listener(recorder)
    session.add_listener(keeper)
    try:
        session.start()
        wait_until(lambda: session.params_state().applied is not None, 5.0, "first PARAM_ACK")
        wanted = msgspec.structs.replace(Params.defaults(), k_phi=35.5, k_phidot=4.5)
        assert session.set_params(wanted).ok
        time.sleep(1.5)
        mark = len(keeper.events)
        relay.unplug()
        keeper.wait_for("disconnected", 2.0, after=mark)
        time.sleep(0.5)
        relay.plug()
        back = time.monotonic()
        keeper.wait_for("reconnected", 2.0, after=mark)
        up = time.monotonic()
        # The station's part: connected at most 0.25 s after the robot's first HELLO since
        # the port returned (the firmware answers the link's PING with one; a loaded host
        # also runs the simulated second slower than a wall second).
        first_hello = relay.robot_sent_after(back, Hello)[0][0]
        assert up - first_hello < 0.25
        verified = keeper.wait_for("params_verified", 2.0, after=mark)
        assert f"0x{params_hash(wanted):08x}" in verified.text
        assert "reboot" not in keeper.codes()[mark:]
        assert session.params_state().applied == wanted
        time.sleep(1.5)
    finally:
        session.close()
        recorder.close()

    with keeper.lock:
        every = [r.seq for _, r in keeper.frames]  # all message types share the counter
    runs = seq_runs(every)
    assert len(runs) == 2, f"frames lost outside the unplug: runs {runs}"
    assert all(n > 400 for _, n in runs)  # 1.5 s at >= ~300 Hz on each side
    live = [seq for seq, _ in keeper.telemetry()]
    rec = read_recording(path)  # the finished file: one file for the whole session
    recorded = [m["seq"] for _, m in rec["/telemetry"]]
    assert recorded == live  # everything the session saw is in the file, in order
    names = [m["name"] for _, m in rec["/log"]]
    assert "link.disconnected" in names
    assert "link.reconnected" in names
    assert "params.params_verified" in names
    t_down = next(t for t, m in rec["/log"] if m["name"] == "link.disconnected")
    t_up = next(t for t, m in rec["/log"] if m["name"] == "link.reconnected")
    tel_t = [t for t, _ in rec["/telemetry"]]
    gap_at = next(i for i in range(1, len(recorded)) if recorded[i] > recorded[i - 1] + 10)
    assert tel_t[gap_at - 1] <= t_down <= t_up <= tel_t[gap_at]  # the gap is the unplug


def test_reconnect_does_not_wait_for_the_heartbeat(relay: PtyRelay) -> None:
    keeper = Keeper()
    session = start_session(relay, keeper)
    try:
        time.sleep(0.5)
        mark = len(keeper.events)
        relay.unplug()
        keeper.wait_for("disconnected", 2.0, after=mark)
        t_unplug = time.monotonic()
        wait_until(lambda: relay.robot_sent_after(t_unplug, Hello), 3.0, "a heartbeat")
        relay.plug()  # right after a heartbeat: the worst phase
        back = time.monotonic()
        keeper.wait_for("reconnected", 3.0, after=mark)
        assert time.monotonic() - back < 0.5
    finally:
        session.close()


@pytest.mark.parametrize("auto_reapply", [False, True])
def test_reboot_is_reported_and_gains_wait_for_the_user(
    relay: PtyRelay, auto_reapply: bool
) -> None:
    keeper = Keeper()
    session = start_session(relay, keeper, auto_reapply=auto_reapply)
    try:
        # An uptime to go back from (a reboot before that: see the test below).
        wait_until(lambda: keeper.last_hello_uptime_ms() >= 1000, 10.0, "a heartbeat")
        wanted = msgspec.structs.replace(Params.defaults(), k_phi=33.0)
        assert session.set_params(wanted).ok
        sets_before = len(relay.sent_by_station(ParamSet))
        mark = len(keeper.events)
        result = session.command(Command.REBOOT)
        assert result.ok, result.reason
        reboot = keeper.wait_for("reboot", 5.0, after=mark)
        assert "DEFAULTS" in reboot.text.upper() or "defaults" in reboot.text
        assert session.snapshot().reboots == 1
        if not auto_reapply:
            keeper.wait_for("reapply_needed", 2.0, after=mark)
            time.sleep(1.5)  # a heartbeat and more: the station must not act on its own
            assert len(relay.sent_by_station(ParamSet)) == sets_before
            state = session.params_state()
            assert state.reapply_needed
            assert state.robot_hash == params_hash(Params.defaults())
            assert session.reapply_params().ok  # the user confirms
        else:
            keeper.wait_for("params_reapply", 2.0, after=mark)
        wait_until(lambda: session.params_state().robot_hash == params_hash(wanted), 3.0)
        assert len(relay.sent_by_station(ParamSet)) == sets_before + 1
    finally:
        session.close()


def test_reboot_before_the_first_heartbeat_is_reported(relay: PtyRelay) -> None:
    keeper = Keeper()
    session = start_session(relay, keeper)
    try:
        # Before the first heartbeat: the boot HELLO (uptime 0) and, on a pty, the one
        # that answers the link's PING (a few ms); handshake tests cover equal uptimes.
        assert keeper.last_hello_uptime_ms() < 1000
        mark = len(keeper.events)
        assert session.command(Command.REBOOT).ok
        wait_until(lambda: keeper.codes()[mark:].count("boot") >= 1, 5.0, "the robot's BOOT")
        keeper.wait_for("reboot", 3.0, after=mark)
    finally:
        session.close()


# ---- the bad parameter corpus ------------------------------------------------------------

_FIELD_INDEX = {f.name: i for i, f in enumerate(PARAM_FIELDS)}


def _corpus() -> list[tuple[str, dict[str, float], ParamStatus]]:
    out: list[tuple[str, dict[str, float], ParamStatus]] = [
        ("nan k_phi", {"k_phi": math.nan}, ParamStatus.NOT_FINITE),
        ("inf k_phidot", {"k_phidot": math.inf}, ParamStatus.NOT_FINITE),
        ("-inf r", {"r": -math.inf}, ParamStatus.NOT_FINITE),
        ("nan kf_r", {"kf_r": math.nan}, ParamStatus.NOT_FINITE),
        ("loop_hz while armed", {"loop_hz": 250}, ParamStatus.REFUSED_MODE),
    ]
    for f in PARAM_FIELDS:
        span = max(abs(f.max - f.min), 1.0)
        above = f.max + span if f.wire_type != "u16" else min(f.max + 1, 65535)
        if f.wire_type == "u16" and above == f.max:
            continue
        out.append((f"{f.name} above max", {f.name: above}, ParamStatus.OUT_OF_BOUNDS))
        below = f.min - span if f.wire_type != "u16" else f.min - 1
        if f.wire_type == "u16" and below < 0:
            continue
        out.append((f"{f.name} below min", {f.name: below}, ParamStatus.OUT_OF_BOUNDS))
    return out


CORPUS = _corpus()
DESTABILISING = [
    ("weak k_phi", {"k_phi": 1.0, "k_phidot": 0.1}),
    ("no k_phi", {"k_phi": 0.0}),
    ("no damping", {"k_phidot": 0.0}),
]

_PARAMS_FMT = "<" + "".join("H" if f.wire_type == "u16" else "f" for f in PARAM_FIELDS)


def param_set_payload(request_id: int, changes: dict[str, float]) -> bytes:
    """A PARAM_SET payload packed by hand (no encoder or station checks)."""
    values = msgspec.structs.asdict(Params.defaults()) | changes
    return struct.pack("<H", request_id) + struct.pack(
        _PARAMS_FMT, *(values[f.name] for f in PARAM_FIELDS)
    )


def raw_param_set(request_id: int, changes: dict[str, float], seq: int) -> bytes:
    """A complete PARAM_SET frame, CRC correct."""
    return build_frame(MsgId.PARAM_SET, seq, param_set_payload(request_id, changes))


def test_bad_parameters_are_refused_by_station_and_firmware_while_balancing(
    sim: SimulatedRobot, relay: PtyRelay
) -> None:
    keeper = Keeper()
    session = start_session(relay, keeper)
    truth: list[float] = []
    sim.on_truth(lambda t: truth.append(t.phi_deg), 100.0)
    try:
        good = params_hash(Params.defaults())
        wait_until(lambda: session.snapshot().mode == Mode.READY, 10.0, "READY")
        assert session.arm().ok
        sim.wait_event("released", timeout_s=10)
        time.sleep(1.0)
        n_truth = len(truth)
        sets_before = len(relay.sent_by_station(ParamSet))

        # 1. The Session API: refused, nothing leaves the station.
        for name, changes, status in CORPUS:
            params = msgspec.structs.replace(Params.defaults(), **changes)
            if status == ParamStatus.REFUSED_MODE:
                result = session.set_params(params)  # refused without raising: a mode rule
                assert result.outcome == "rejected", name
                assert result.status == status, name
                continue
            with pytest.raises(DesignError):
                session.set_params(params)
            rejected = session.params_state().rejected
            assert rejected is not None
            assert rejected.status == status, name
            assert rejected.station_side
        for name, changes in DESTABILISING:
            params = msgspec.structs.replace(Params.defaults(), **changes)
            with pytest.raises(DesignError):
                session.set_params(params)
            rejected = session.params_state().rejected
            assert rejected is not None
            assert rejected.status == ParamStatus.UNSTABLE, name
        time.sleep(0.3)
        assert len(relay.sent_by_station(ParamSet)) == sets_before

        # 2. Raw frames straight to the firmware: every one answered with its refusal.
        for i, (name, changes, status) in enumerate(CORPUS):
            rid = 40000 + i
            relay.inject(raw_param_set(rid, changes, 30000 + i))
            ack = wait_until(
                lambda rid=rid: next((a for a in keeper.acks() if a.request_id == rid), None),
                3.0,
                f"PARAM_ACK for {name}",
            )
            assert ParamStatus(ack.status) == status, name
            field = next(iter(changes))
            assert ack.field == _FIELD_INDEX[field], name
            assert ack.param_hash == good, name
            assert ack.params == Params.defaults(), name
        # Truncated and padded PARAM_SETs (CRC correct): dropped by the frame decoder.
        # Truncated and padded PARAM_SETs with a correct CRC, and one cut on the wire:
        # the frame decoder drops them, nothing answers.
        good_set = param_set_payload(41001, {"k_phi": 80.0})
        for seq, payload in ((31001, good_set[:-1]), (31002, good_set + b"\x00")):
            relay.inject(seal(build_body(MsgId.PARAM_SET, seq, payload)))
        whole = raw_param_set(41003, {"k_phi": 80.0}, 31003)
        relay.inject(whole[: len(whole) // 2] + DELIMITER)
        time.sleep(1.2)  # a heartbeat later
        assert not [a for a in keeper.acks() if a.request_id in (41001, 41002, 41003)]
        hellos = [r.message for _, r in keeper.frames if isinstance(r.message, Hello)]
        assert hellos[-1].param_hash == good  # nothing was applied
        assert session.snapshot().mode == Mode.ARMED
        phi = truth[n_truth:]
        assert len(phi) > 100
        assert max(abs(p) for p in phi) < 3.0  # it kept balancing
    finally:
        session.close()
