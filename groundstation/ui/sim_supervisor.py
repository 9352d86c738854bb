"""Keeping the live station's simulated robot alive: restart a simulator that died.

The session opens one port path for its whole life and reopens that same path
when the port vanishes. :class:`SimSupervisor` owns such a path, a symlink in
its own directory, and points it at the pty of the simulator it runs. When the
simulator process ends (killed, crashed) the supervisor removes the symlink at
once (a reused ``/dev/pts/N`` must never be opened as the robot), says so on
one line, starts a new simulator after a backoff (0.5 s, doubling up to 10 s
while starts keep failing) and points the symlink at the new pty: the link
reconnects by itself and the session sees a robot that rebooted.

The supervisor is also the controller's ``SimControls``: Push, Set tilt and
Reset go to whichever simulator runs now, so they work again after a restart.
"""

from __future__ import annotations

import contextlib
import logging
import os
import shutil
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from groundstation.errors import SimError

if TYPE_CHECKING:
    from groundstation.listener import SimTruth
    from groundstation.sim import SimulatedRobot

logger = logging.getLogger(__name__)

NoticeLevel = Literal["info", "warning", "error"]

BACKOFF_S = (0.5, 1.0, 2.0, 5.0, 10.0)
#: A simulator that ran this long before it died starts the backoff from its first step.
STABLE_S = 30.0
POLL_S = 0.05


@dataclass(frozen=True, slots=True)
class SimNotice:
    """The supervisor's last message, for the page and the log."""

    level: NoticeLevel
    text: str
    t_s: float  # time.time() of the message


class SimSupervisor:
    """One simulated robot at a time behind :attr:`port`, restarted when it dies.

    Parameters
    ----------
    start
        Starts a simulator (``SimulatedRobot(...)``); called again for every restart.
    notify
        Called with every notice (from the supervisor's thread): the station's event log.
    backoff_s
        Waits before each restart attempt while the previous attempts failed.
    poll_s
        How often the process is checked.

    """

    def __init__(
        self,
        start: Callable[[], SimulatedRobot],
        *,
        notify: Callable[[SimNotice], None] | None = None,
        backoff_s: tuple[float, ...] = BACKOFF_S,
        poll_s: float = POLL_S,
    ) -> None:
        self._start = start
        self._notify = notify
        self._backoff_s = backoff_s
        self._poll_s = poll_s
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._truth: tuple[Callable[[SimTruth], None], float] | None = None
        self._dir = Path(tempfile.mkdtemp(prefix="groundstation-sim-"))
        self._port = self._dir / "ttySIM"
        self.restarts = 0
        self._attempt = 0  # steps into backoff_s of the current restart
        self.notice: SimNotice | None = None
        self._robot: SimulatedRobot | None = None
        try:
            self._robot = start()
            self._point_at(self._robot)
        except BaseException:
            shutil.rmtree(self._dir, ignore_errors=True)
            raise
        self._started_s = time.monotonic()
        self._thread = threading.Thread(target=self._watch, name="sim-supervisor", daemon=True)
        self._thread.start()

    # -- what the station uses ---------------------------------------------------------

    @property
    def port(self) -> str:
        """The port path for the session: the pty of whichever simulator runs now."""
        return str(self._port)

    @property
    def robot(self) -> SimulatedRobot | None:
        """The simulator running now; None while it restarts."""
        with self._lock:
            return self._robot

    @property
    def running(self) -> bool:
        """True while a simulator process runs behind :attr:`port`."""
        robot = self.robot
        return robot is not None and robot.running

    def on_truth(self, callback: Callable[[SimTruth], None], rate_hz: float = 100.0) -> None:
        """Stream the true state into ``callback``, from this and every later simulator."""
        with self._lock:
            self._truth = (callback, rate_hz)
            robot = self._robot
        if robot is not None:
            robot.on_truth(callback, rate_hz)

    def _current(self, what: str) -> SimulatedRobot:
        robot = self.robot
        if robot is None or not robot.running:
            msg = f"the simulated robot is restarting: {what} not possible now"
            raise SimError(msg)
        return robot

    def push(self, impulse_rad_s: float) -> float:
        """Push the simulator running now (``SimulatedRobot.push``)."""
        return self._current("push").push(impulse_rad_s)

    def reset(self) -> None:
        """Reset the simulator running now."""
        self._current("reset").reset()

    def set_tilt(self, tilt_deg: float) -> None:
        """Set the tilt of the simulator running now."""
        self._current("set tilt").set_tilt(tilt_deg)

    def close(self) -> None:
        """Stop watching and stop the simulator (idempotent, never raises)."""
        self._stop.set()
        if self._thread is not threading.current_thread():
            self._thread.join(timeout=5.0)
        with self._lock:
            robot, self._robot = self._robot, None
        if robot is not None:
            try:
                robot.close()
            except Exception as exc:
                logger.warning("stopping the simulated robot failed: %s", exc)
        shutil.rmtree(self._dir, ignore_errors=True)

    def __enter__(self) -> SimSupervisor:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- supervision -------------------------------------------------------------------

    def _point_at(self, robot: SimulatedRobot) -> None:
        """Point :attr:`port` at ``robot``'s pty (atomically: the link never sees a gap)."""
        target = robot.pty_path or os.path.realpath(robot.port)
        tmp = self._dir / "ttySIM.new"
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()
        tmp.symlink_to(target)
        tmp.replace(self._port)

    def _say(self, level: NoticeLevel, text: str) -> None:
        notice = SimNotice(level, text, time.time())
        self.notice = notice
        getattr(logger, level)("%s", text)
        if self._notify is not None:
            try:
                self._notify(notice)
            except Exception as exc:  # the event log must not stop the supervision
                logger.warning("could not report the simulator's state: %s", exc)

    def _watch(self) -> None:
        while not self._stop.wait(self._poll_s):
            robot = self.robot
            if robot is None or robot.running:
                continue
            self._restart(robot)

    def _wait_s(self) -> float:
        return self._backoff_s[min(self._attempt, len(self._backoff_s) - 1)]

    def _restart(self, dead: SimulatedRobot) -> None:
        with contextlib.suppress(FileNotFoundError):
            self._port.unlink()  # first: the dead pty's number may be handed out again
        with self._lock:
            self._robot = None
        up_s = time.monotonic() - self._started_s
        why = _exit_text(dead)
        with contextlib.suppress(Exception):
            dead.close()
        # A simulator that dies soon after its restart is a crash loop: wait longer each time.
        self._attempt = self._attempt + 1 if self.restarts and up_s < STABLE_S else 0
        self._say(
            "warning",
            f"simulated robot stopped ({why}) after {up_s:.0f} s; "
            f"restarting in {self._wait_s():g} s",
        )
        t_down = time.monotonic()
        while not self._stop.wait(self._wait_s()):
            try:
                robot = self._start()
            except Exception as exc:  # SimError, OSError: one line, then a longer wait
                self._attempt += 1
                self._say(
                    "error",
                    f"simulated robot did not restart: {exc}; next try in {self._wait_s():g} s",
                )
                continue
            if self._stop.is_set():
                robot.close()
                return
            with self._lock:
                truth = self._truth
            if truth is not None:
                try:
                    robot.on_truth(*truth)
                except SimError as exc:
                    logger.warning("no truth stream from the new simulator: %s", exc)
            self._point_at(robot)
            with self._lock:
                self._robot = robot
            self._started_s = time.monotonic()
            self.restarts += 1
            self._say(
                "info",
                f"simulated robot restarted after {time.monotonic() - t_down:.1f} s "
                f"(restart {self.restarts}); the link reconnects by itself",
            )
            return


def _exit_text(robot: SimulatedRobot) -> str:
    """How the simulator stopped: its exit record if it wrote one (a SIGKILL writes none)."""
    record = robot.exit_record
    if record is not None:
        return f"process {robot.pid} exited, simavr state {record.get('state', '?')}"
    return f"process {robot.pid} ended without its exit record"
