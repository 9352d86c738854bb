"""The robot's shape as the 3D view and the recordings' scene draw it.

One owner for the drawn dimensions: the robot file's body (height, width,
IMU height) and wheel radius, plus the two sizes a robot file does not need
for physics and therefore does not hold (the body's depth and the wheels'
width), which are drawing choices fixed here.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

from groundstation.errors import RobotFileError
from groundstation.robot._load import load_robot, parse_robot
from groundstation.robot._types import Robot

__all__ = ["BODY_DEPTH_M", "WHEEL_WIDTH_M", "RobotGeometry", "recorded_geometry"]

_log = logging.getLogger(__name__)

BODY_DEPTH_M = 0.045
"""Front to back of the drawn body: a plausible chassis plate stack (no physics uses it)."""

WHEEL_WIDTH_M = 0.026
"""Width of a drawn wheel (65 mm robot wheels are about this wide; no physics uses it)."""


@dataclass(frozen=True, slots=True)
class RobotGeometry:
    """The dimensions a drawing of the robot needs, in metres."""

    body_height_m: float
    body_width_m: float
    body_depth_m: float
    imu_height_m: float
    wheel_radius_m: float
    wheel_width_m: float

    @classmethod
    def from_robot(cls, robot: Robot) -> RobotGeometry:
        """The drawn shape of a robot file's robot."""
        return cls(
            body_height_m=robot.body.height_m,
            body_width_m=robot.body.width_m,
            body_depth_m=BODY_DEPTH_M,
            imu_height_m=robot.body.imu_height_m,
            wheel_radius_m=robot.base.wheel_radius_m,
            wheel_width_m=WHEEL_WIDTH_M,
        )

    @classmethod
    def default(cls) -> RobotGeometry:
        """The default robot file's shape (the paper's robot)."""
        return cls.from_robot(load_robot())


def recorded_geometry(robot_record: Mapping[str, str]) -> RobotGeometry:
    """The shape of the robot a recording's ``robot`` metadata record describes.

    A recording from before robot files (no record), or one whose file no longer
    validates, is drawn as the default robot, with one log line for the latter.
    """
    text = robot_record.get("toml")
    if text is None:
        return RobotGeometry.default()
    try:
        return RobotGeometry.from_robot(parse_robot(text, path=Path("<recording>")))
    except RobotFileError as exc:
        _log.warning("the recording's robot file is not valid here, drawn as the default: %s", exc)
        return RobotGeometry.default()
