"""Bring-up's motors-and-encoders step on the real firmware, the simulated robot wired wrong."""

from __future__ import annotations

import pytest

from groundstation.bringup.steps import SimHand
from groundstation.bringup.watch import TelemetryWatch
from groundstation.bringup.wheel_step import wheels_step
from groundstation.session import Session
from groundstation.sim import SimConfig, SimulatedRobot

pytestmark = [pytest.mark.sim, pytest.mark.slow]

MISWIRINGS = [
    {},
    {"motor_left_reversed": True},
    {"encoder_right_reversed": True},
    {"motor_right_reversed": True, "encoder_right_reversed": True},
    {"motor_left_reversed": True, "encoder_left_reversed": True, "motor_right_reversed": True},
]


@pytest.mark.parametrize("miswire", MISWIRINGS, ids=lambda m: ",".join(m) or "wired_right")
def test_the_wheels_step_finds_each_reversal(miswire: dict[str, bool]) -> None:
    config = SimConfig(motor_model="dc", hold=True, tilt_deg=0.0, **miswire)
    with SimulatedRobot(config=config, seed=5) as robot:
        session = Session(robot.port)
        watch = TelemetryWatch()
        session.add_listener(watch)
        session.start()
        try:
            result, fixes = wheels_step(session, watch, SimHand(robot))
            after = session.latest()
        finally:
            session.close()
    assert fixes is not None, result.line
    for key in (
        "motor_left_reversed",
        "motor_right_reversed",
        "encoder_left_reversed",
        "encoder_right_reversed",
    ):
        assert result.values[key] == miswire.get(key, False), (key, result.line)
    assert result.verdict == ("fixed" if miswire else "pass")
    for side in ("left", "right"):
        # the simulated 25GA370 lifted: breaks free at duty 0.0724; ~55 rad/s no-load at 0.3
        assert 0.03 < float(result.values[f"breakaway_duty_{side}"]) < 0.15  # type: ignore[arg-type]
        assert float(result.values[f"free_speed_rad_s_{side}"]) > 5.0  # type: ignore[arg-type]
    # the motor test ended with the step: motors off, the robot not armed
    assert after is not None
    assert (after.duty_left, after.duty_right) == (0, 0)
