"""Whether a real robot's drive and geometry are the ones its robot file describes.

The robot reports its parameters in every PARAM_ACK. When the fields the robot
file decides (wheel radius, encoder counts, motor constants, battery, limits)
disagree with the file, the station says which, with both values, in one log
line, and changes nothing: a real robot's parameters change only when the user
applies a set.
"""

from __future__ import annotations

import threading
from typing import TYPE_CHECKING

from groundstation.robot.firmware_params import ParamDifference, robot_differences
from protocol.messages import ParamAck
from protocol.spec import ParamStatus

if TYPE_CHECKING:
    from groundstation.link.stats import LinkStats
    from groundstation.listener import SimTruth, StationEvent
    from groundstation.robot import Robot
    from groundstation.session import Session
    from protocol.codec import Received

__all__ = ["RobotFileCheck"]


class RobotFileCheck:
    """A SessionListener that compares every reported parameter set with the robot file.

    It speaks when the answer changes: the first report, and whenever the set of
    differing fields changes (a user's Apply, a reboot into other parameters).
    """

    def __init__(self, session: Session, robot: Robot) -> None:
        self._session = session
        self._robot = robot
        self._lock = threading.Lock()
        self._last: tuple[str, ...] | None = None
        self.differences: tuple[ParamDifference, ...] = ()

    def on_received(self, t_ns: int, received: Received) -> None:
        """Compare the parameters of each successful PARAM_ACK."""
        message = received.message
        if not isinstance(message, ParamAck) or message.status != ParamStatus.OK:
            return
        differences = robot_differences(message.params, self._robot)
        names = tuple(d.field for d in differences)
        with self._lock:
            if names == self._last:
                return
            first = self._last is None
            self._last = names
            self.differences = differences
        name = self._robot.name
        if differences:
            lines = "; ".join(d.line() for d in differences)
            text = f"the robot's parameters differ from robot file {name}: {lines}"
            self._session.emit("warning", "station", "robot_file", text)
        elif not first:
            self._session.emit(
                "info", "station", "robot_file", f"the robot now matches robot file {name}"
            )

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        """Not used."""

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        """Not used."""

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        """Not used."""
