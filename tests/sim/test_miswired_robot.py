"""A robot built wrong does not balance as it is: the real firmware refuses or faults, at once.

``tests/robots/miswired.toml`` is the paper's robot with the left motor's leads swapped
and the IMU facing backward; the firmware is not told. Its filter then reads the lean
with the wrong sign and half the drive pushes the wrong way: the first ARM must end in
a refusal or a fault within a few seconds, with the wheels never running away.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.errors import SimError
from groundstation.record import open_recording
from groundstation.robot import load_robot
from groundstation.sim.headless import run_headless

pytestmark = pytest.mark.sim

MISWIRED = Path(__file__).resolve().parents[1] / "robots" / "miswired.toml"
FAULT_WITHIN_S = 3.0
WHEEL_SPEED_MAX_MPS = 1.0  # a runaway is metres per second (an 8 rad/s fall: 5.6 m/s)


def test_the_miswired_robot_is_refused_or_faults_within_seconds_never_runs_away(
    tmp_path: Path,
) -> None:
    record = tmp_path / "miswired.mcap"
    lines: list[str] = []
    try:
        summary = run_headless(
            duration_s=6.0,
            seed=3,
            fast=True,
            record=record,
            progress=lines.append,
            robot_file=load_robot(MISWIRED),
        )
    except SimError as exc:
        # A firmware that knows its wiring was never confirmed refuses to arm.
        assert "ARM refused" in str(exc)
        assert "\n" not in str(exc)
        return
    assert summary.final_mode == "fault", lines
    assert summary.final_fault in ("tilt", "runaway"), lines
    with open_recording(record) as recording:
        telemetry = [m.data for m in recording.messages(["/telemetry"]) if m.data]
        truth = [m.data for m in recording.messages(["/sim/truth"]) if m.data]
    armed = next(t for t in telemetry if t["mode"] == "armed")
    fault = next(t for t in telemetry if t["mode"] == "fault")
    faulted_after_s = (fault["t_mcu_us"] - armed["t_mcu_us"]) * 1e-6
    assert 0.0 < faulted_after_s < FAULT_WITHIN_S
    # The firmware read the 5 deg backward lean it was released at as a forward one.
    assert armed["kf_angle_deg"] == pytest.approx(-5.0, abs=0.5)
    assert max(abs(s["x_dot_mps"]) for s in truth) < WHEEL_SPEED_MAX_MPS
    # After the fault the motors are off: the truth's currents are zero.
    after = [s for s in truth if s["t_sim_s"] > fault["t_mcu_us"] * 1e-6 + 0.1]
    assert after
    assert all(s["i_left_a"] == s["i_right_a"] == 0.0 for s in after)
