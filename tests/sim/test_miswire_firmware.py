"""What the real firmware sees of a miswired robot it was not told about: its own TELEMETRY.

Held at +5 deg (leaning backward), then turned by hand to +15 deg with the wheels on
the floor (x held, so each wheel turns 10 deg relative to the body): the firmware's
accelerometer angle atan2(ax, az) and its encoder counts, against what the mounting
table (``protocol.imu_mount``) and a reversed encoder predict.
"""

from __future__ import annotations

import dataclasses
import math
from typing import Any

import pytest

from groundstation.sim import SimConfig, SimulatedRobot
from protocol.imu_mount import mount_named

from .station import Station

pytestmark = pytest.mark.sim

START_DEG, END_DEG = 5.0, 15.0
CFG = SimConfig(tilt_deg=START_DEG, hold=True, seed=4, bias_rw_dps=0.0)


def _acc_angle_deg(mount: str, tilt_deg: float) -> float:
    """atan2(ax, az) of the chip's reading at rest at tilt_deg (the firmware's formula)."""
    g = 1.0
    phi = math.radians(tilt_deg)
    ax, _, az, *_ = mount_named(mount).to_chip(
        (g * math.sin(phi), 0.0, g * math.cos(phi), 0.0, 0.0, 0.0)
    )
    return math.degrees(math.atan2(ax, az))


def _mean_angle_deg(frames: list[Any]) -> float:
    # a mean of angles near +-180 deg must not average to 0
    s = sum(math.sin(math.radians(f.acc_angle_deg)) for f in frames)
    c = sum(math.cos(math.radians(f.acc_angle_deg)) for f in frames)
    return math.degrees(math.atan2(s, c))


def _angle_diff_deg(a: float, b: float) -> float:
    return (a - b + 180.0) % 360.0 - 180.0


@pytest.mark.parametrize(
    ("changes", "mount"),
    [
        ({}, "standard"),
        ({"imu_mount": "x_backward"}, "x_backward"),
        ({"imu_mount": "upside_down"}, "upside_down"),
        ({"encoder_left_reversed": True}, "standard"),
        ({"encoder_right_reversed": True}, "standard"),
    ],
    ids=["right", "x_backward", "upside_down", "encoder_left", "encoder_right"],
)
def test_the_firmware_reads_the_miswiring_it_was_not_told_about(
    changes: dict[str, Any], mount: str
) -> None:
    cfg = dataclasses.replace(CFG, **changes)
    with SimulatedRobot(config=cfg, fast=True) as robot:
        station = Station(robot, truth_hz=0.0)
        try:
            station.wait_t(1.0)
            before = [f for f in station.telemetry() if f.t_us * 1e-6 >= 0.6]
            robot.hold(END_DEG, over_s=0.5)
            t_turned = station.t_s() + 0.5
            station.wait_t(t_turned + 0.5)
            after = [f for f in station.telemetry() if f.t_us * 1e-6 >= t_turned + 0.2]
        finally:
            station.close()
    assert len(before) > 50
    assert len(after) > 50
    for frames, tilt in ((before, START_DEG), (after, END_DEG)):
        expect = _acc_angle_deg(mount, tilt)
        assert abs(_angle_diff_deg(_mean_angle_deg(frames), expect)) < 0.5, (tilt, expect)
    # the turn turned each wheel 10 deg relative to the body: 41.6 counts of 1496
    counts = (END_DEG - START_DEG) / 360.0 * cfg.enc_cpr
    for side in ("left", "right"):
        reversed_ = bool(changes.get(f"encoder_{side}_reversed"))
        moved = getattr(after[-1], f"enc_{side}") - getattr(before[-1], f"enc_{side}")
        assert moved == pytest.approx(-counts if reversed_ else counts, abs=1.5), side
