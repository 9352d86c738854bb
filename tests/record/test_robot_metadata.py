"""A recording says which robot it was: the robot file, the simulator's motor model, its shape."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from mcap.reader import make_reader

from groundstation.record import Recorder, open_recording
from groundstation.record.summary import summarize
from groundstation.record.synthetic import SyntheticSession, play
from groundstation.robot import load_robot
from groundstation.robot.geometry import RobotGeometry

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"


def test_the_robot_file_and_motor_model_are_recorded_and_shown(tmp_path: Path) -> None:
    robot = load_robot(TEST_ROBOTS / "heavy_tall.toml")
    path = tmp_path / "run.mcap"
    with Recorder(
        path,
        metadata={
            "robot": {"name": robot.name, "toml": robot.toml_text},
            "sim": {"motor_model": "dc", "seed": "3"},
        },
        geometry=RobotGeometry.from_robot(robot),
    ) as recorder:
        play(recorder, iter(SyntheticSession().items()))
    with open_recording(path) as recording:
        assert recording.robot == {"name": "heavy_tall", "toml": robot.toml_text}
        assert recording.sim == {"motor_model": "dc", "seed": "3"}
        summary = summarize(recording)
    assert "robot         heavy_tall, simulated (dc)" in summary.lines()
    assert summary.to_dict()["robot_name"] == "heavy_tall"
    # The scene draws this robot's body, not the paper's.
    with path.open("rb") as f:
        scene = next(json.loads(m.data) for _, _, m in make_reader(f).iter_messages(["/scene"]))
    entities = {e["id"]: e for e in scene["entities"]}
    size = entities["robot/body"]["cubes"][0]["size"]
    assert (size["y"], size["z"]) == pytest.approx((robot.body.width_m, robot.body.height_m))


def test_a_recording_without_a_robot_file_says_so(tmp_path: Path) -> None:
    path = tmp_path / "old.mcap"
    with Recorder(path) as recorder:
        play(recorder, iter(SyntheticSession().items()))
    with open_recording(path) as recording:
        assert (recording.robot, recording.sim) == ({}, {})
        lines = summarize(recording).lines()
    assert "robot         n/a (no robot file recorded)" in lines
