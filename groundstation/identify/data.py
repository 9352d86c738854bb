"""A recording's armed telemetry as arrays, and why it cannot be fitted when it cannot.

``load_session`` reads ``/telemetry`` and the ``robot`` metadata of a recording and
returns the armed span as numpy arrays on the robot's clock (``t_mcu_us``,
unwrapped). It refuses, with one line each, what no fit can be trusted on: a file
without telemetry or robot file, a session that never armed or was armed too
briefly, a FAULT while armed, a recording of another robot file than the one
given, and the paper's ideal force source (the fit is of the wheeled robot on DC
motors).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import numpy.typing as npt

from groundstation.errors import GroundstationError, RobotFileError
from groundstation.robot import Robot, parse_robot

__all__ = ["MIN_ARMED_S", "ArmedTelemetry", "IdentifyError", "load_session"]

FloatArray = npt.NDArray[np.float64]

MIN_ARMED_S = 5.0
"""Fewer armed seconds than this hold too few wheel-turning windows for a fit."""

_SKIP_AFTER_ARM_S = 0.5
"""The release transient: the hand lets go and the filters settle."""

_U32 = 1 << 32


class IdentifyError(GroundstationError, ValueError):
    """A recording the plant cannot be identified from (the message says why)."""


@dataclass(frozen=True, slots=True, eq=False)
class ArmedTelemetry:
    """The armed span of a recording, one row per frame (robot clock).

    ``duty_left``/``duty_right`` are signed fractions of full duty, ``batt_v`` the
    voltage the firmware's drive used, ``wheel_left_rad``/``wheel_right_rad`` the
    wheels' angles relative to the body from the encoders.
    """

    robot: Robot
    t_s: FloatArray
    gyro_rate_rad_s: FloatArray
    kf_angle_rad: FloatArray
    u_n: FloatArray
    duty_left: FloatArray
    duty_right: FloatArray
    batt_v: FloatArray
    wheel_left_rad: FloatArray
    wheel_right_rad: FloatArray
    excitation: str

    @property
    def duration_s(self) -> float:
        """Armed seconds used."""
        return float(self.t_s[-1] - self.t_s[0]) if self.t_s.size else 0.0


def _recorded_robot(text: str, path: Path) -> Robot:
    try:
        return parse_robot(text, path=path)
    except RobotFileError as exc:
        raise IdentifyError(f"{path}: the recording's robot file does not load ({exc})") from None


def _same_file(recorded: Robot, given: Robot, path: Path) -> None:
    if tomllib.loads(recorded.toml_text) != tomllib.loads(given.toml_text):
        raise IdentifyError(
            f"{path} is a recording of robot file {recorded.name!r}, not of {given.path} "
            f"({given.name!r}): a fit against another robot's file cannot be trusted"
        )


def load_session(path: Path, robot: Robot | None = None) -> ArmedTelemetry:
    """Read the armed telemetry of the recording ``path``.

    Parameters
    ----------
    path
        A recording (``.mcap``).
    robot
        The robot file the recording must be of (``--robot``); None: the recording's own.

    Raises
    ------
    IdentifyError
        No telemetry, no robot file (recorded or given), never armed or armed for less
        than :data:`MIN_ARMED_S`, a FAULT while armed, another robot file than ``robot``,
        or the ideal force source.
    RecordError
        Not a recording at all.

    """
    from groundstation.record import open_recording

    columns = (
        "t_mcu_us", "gyro_rate_dps", "kf_bias_dps", "kf_angle_deg", "u",
        "duty_left", "duty_right", "batt_mv", "enc_left", "enc_right",
    )  # fmt: skip
    rows: list[tuple[float, ...]] = []
    modes: list[str] = []
    faults: list[str] = []
    with open_recording(path) as recording:
        robot_text = recording.robot.get("toml")
        sim = dict(recording.sim)
        if "/telemetry" not in recording.topics:
            raise IdentifyError(f"{path} has no /telemetry: nothing to identify the plant from")
        for message in recording.messages(["/telemetry"]):
            data = message.data
            if data is None:
                continue
            try:
                rows.append(tuple(float(data[c]) for c in columns))
            except (KeyError, TypeError, ValueError):
                continue
            modes.append(str(data.get("mode")))
            faults.append(str(data.get("fault")))
    if robot_text is not None:
        recorded = _recorded_robot(robot_text, path)
        if robot is not None:
            _same_file(recorded, robot, path)
        robot = recorded
    elif robot is None:
        raise IdentifyError(f"{path} holds no robot file: give the robot's with --robot FILE")
    if sim.get("motor_model") == "ideal_force":
        raise IdentifyError(
            f"{path} ran the ideal force source (the paper's cart): identify fits the "
            "wheeled robot on DC motors"
        )
    if not rows:
        raise IdentifyError(f"{path} has no /telemetry frames: nothing to identify the plant from")
    table = np.array(rows, dtype=np.float64)
    armed = np.array([m == "armed" for m in modes])
    if not armed.any():
        raise IdentifyError(f"{path}: the robot was never armed, so it was never excited")
    first = int(np.argmax(armed))
    last = first + int(np.argmin(armed[first:])) if not armed[first:].all() else len(armed)
    t_us = np.unwrap(table[:, 0], period=_U32)
    after = [i for i in range(first, len(modes)) if modes[i] == "fault" or faults[i] != "none"]
    if after:
        i = after[0]
        raise IdentifyError(
            f"{path}: FAULT {faults[i].upper()} at t={(t_us[i] - t_us[first]) * 1e-6:.2f} s "
            "after arming: the robot was not balancing on its own, the fit cannot be trusted"
        )
    t = t_us * 1e-6
    span = np.arange(first, last)
    span = span[t[span] >= t[first] + _SKIP_AFTER_ARM_S]
    if span.size < 2 or t[span[-1]] - t[span[0]] < MIN_ARMED_S:
        armed_s = float(t[last - 1] - t[first])
        raise IdentifyError(
            f"{path}: armed for {armed_s:.1f} s, too short to identify the plant "
            f"(needs {MIN_ARMED_S + _SKIP_AFTER_ARM_S:g} s)"
        )
    cols = table[span]
    counts_to_rad = 2.0 * np.pi / robot.encoder.counts_per_rev
    return ArmedTelemetry(
        robot=robot,
        t_s=t[span],
        gyro_rate_rad_s=np.radians(cols[:, 1] - cols[:, 2]),
        kf_angle_rad=np.radians(cols[:, 3]),
        u_n=cols[:, 4],
        duty_left=cols[:, 5] / 255.0,
        duty_right=cols[:, 6] / 255.0,
        batt_v=cols[:, 7] * 1e-3,
        wheel_left_rad=cols[:, 8] * counts_to_rad,
        wheel_right_rad=cols[:, 9] * counts_to_rad,
        excitation=sim.get("identify_excitation", "unknown"),
    )
