"""groundstation bringup on the simulated robot of a miswired robot file, the firmware not told."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from groundstation.bringup.prompt import PromptHand
from groundstation.bringup.run import run_bringup
from groundstation.robot import load_robot
from groundstation.sim.headless import Push, run_headless

pytestmark = [pytest.mark.sim, pytest.mark.slow]

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def test_bringup_finds_the_backward_imu_and_the_reversed_motor_and_writes_them(
    tmp_path: Path,
) -> None:
    path = tmp_path / "miswired.toml"
    shutil.copy(TEST_ROBOTS / "miswired.toml", path)
    lines: list[str] = []
    report = run_bringup(
        load_robot(path),
        serial_port=None,
        hand=PromptHand(yes=True, say=lines.append),
        write=True,
        progress=lines.append,
    )
    by_name = {step.name: step for step in report.steps}
    assert by_name["imu"].verdict == "fixed"
    assert by_name["imu"].line.startswith("IMU mounted x_backward")
    assert by_name["gyro"].verdict == "pass"
    assert by_name["wheels"].verdict == "fixed"
    assert by_name["wheels"].line.startswith("the left motor's leads are reversed; the right")
    assert by_name["loop"].verdict == "pass"
    assert report.ok
    assert lines[-1] == f"wrote [wiring] to {path}"
    written = load_robot(path)
    assert written.wiring.imu_mount == "x_backward"
    assert written.wiring.motor_left_reversed
    assert not written.wiring.motor_right_reversed
    assert not written.wiring.encoder_left_reversed
    assert not written.wiring.encoder_right_reversed
    assert written.wiring.confirmed
    # the simulated mistakes stay what they were
    assert written.sim.miswire.imu_mount == "x_backward"
    assert written.sim.miswire.motor_left_reversed

    # the same robot, wired as wrong as before, now balances and recovers a push: the
    # station gave the firmware the [wiring] bring-up wrote (the firmware recalibrated
    # under the new mounting before the ARM)
    summary = run_headless(
        duration_s=15.0,
        pushes=[Push(8.0, 1.0)],
        seed=3,
        fast=True,
        robot_file=written,
        motor_model="dc",
    )
    assert (summary.final_mode, summary.final_fault) == ("armed", "none")
    assert summary.lost == 0
    (push,) = summary.pushes
    assert push.recovery_s is not None, summary.lines()
    assert push.recovery_s < 1.0
