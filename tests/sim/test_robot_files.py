"""Robot files on the simulated robot: each balances on DC motors with its designed gains."""

from __future__ import annotations

import tomllib
from pathlib import Path

import pytest

from groundstation.record import open_recording
from groundstation.record.summary import summarize
from groundstation.robot import DEFAULT_ROBOT_FILE, load_robot
from groundstation.sim.headless import run_headless

pytestmark = [pytest.mark.sim, pytest.mark.slow]

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"


@pytest.mark.parametrize(
    ("robot_file", "settled_within_deg"),
    [
        (DEFAULT_ROBOT_FILE, 1.0),
        # Its file holds position (see its [control]): the motors' friction makes that a
        # stick-slip within ~2 cm, leaning up to ~1.4 deg as the wheels break free.
        (TEST_ROBOTS / "heavy_tall.toml", 2.0),
        (TEST_ROBOTS / "lipo_2s.toml", 1.0),
    ],
    ids=["paper", "heavy_tall", "lipo_2s"],
)
def test_a_robot_file_balances_on_dc_motors_with_its_designed_gains(
    robot_file: Path, settled_within_deg: float, tmp_path: Path
) -> None:
    robot = load_robot(robot_file)
    lines: list[str] = []
    record = tmp_path / "run.mcap"
    # A minute: a 2-state law drifts, and a robot that balances and then runs away is not
    # balancing.
    summary = run_headless(
        duration_s=60.0,
        seed=3,
        fast=True,
        record=record,
        progress=lines.append,
        robot_file=robot,
        motor_model="dc",
    )
    assert any(line.startswith("gains from the robot file (wheeled model)") for line in lines)
    assert summary.lost == 0
    assert (summary.final_mode, summary.final_fault) == ("armed", "none")
    # Released at 5 deg: settled from 3 s after arming, to the end of the minute.
    assert summary.max_tilt_after_settling_deg is not None
    assert summary.max_tilt_after_settling_deg < settled_within_deg, lines[-6:]
    if summary.position_hold:
        assert abs(summary.x_drift_m) < 0.05

    with open_recording(record) as recording:
        assert recording.robot["name"] == robot.name
        assert tomllib.loads(recording.robot["toml"]) == tomllib.loads(robot.toml_text)
        assert recording.sim["motor_model"] == "dc"
        described = summarize(recording)
    assert (described.robot_name, described.motor_model) == (robot.name, "dc")
    assert f"robot         {robot.name}, simulated (dc)" in described.lines()
