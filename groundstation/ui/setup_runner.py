"""The station's bring-up runner: one step at a time, on a worker thread, for every page.

The Setup tab of each page asks this runner to run a step (or all of them);
the runner refuses while another step runs (on any page: the robot is one),
runs the step of ``groundstation.bringup.steps`` on its own thread (never in
viser's callback thread), and tells every subscribed tab what changed: the
step running and on whose page, how long it has run, each step's result, the
tilt the raw accelerometer gives. A run is stopped (``cancel``) by its page's
Cancel or by the page closing; the step then ends at its next hand move or
telemetry wait and the runner is free again.

In simulation the simulated robot's scenario hand moves it (``SimHand``); on a
real robot the page's own ``PageHand`` asks the user.
"""

from __future__ import annotations

import contextlib
import logging
import math
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final, Literal

from groundstation.bringup.mounting import MountFinding
from groundstation.bringup.steps import (
    STILL_S,
    TURN_S,
    Hand,
    SimHand,
    StepResult,
    calibrate_step,
    imu_step,
    loop_timing_step,
    refuse_armed,
)
from groundstation.bringup.watch import Sample, TelemetryWatch
from groundstation.errors import BringupError, GroundstationError, RobotFileError, SimError
from groundstation.ui.setup_hand import PageHand, StepCancelled
from protocol.imu_mount import MOUNTS_BY_CODE, STANDARD, ImuMount

if TYPE_CHECKING:
    from groundstation.session import Session
    from groundstation.sim._robot import SimulatedRobot

logger = logging.getLogger(__name__)

__all__ = ["STEPS", "STEP_TITLES", "SetupRunner", "SetupState", "StepName"]

StepName = Literal["imu", "gyro", "loop"]

STEPS: Final[tuple[StepName, ...]] = ("imu", "gyro", "loop")
"""The steps bring-up can run on this firmware, in the order Run all takes them."""

STEP_TITLES: Final[dict[StepName, str]] = {
    "imu": "IMU mounting",
    "gyro": "Gyro calibration",
    "loop": "Loop timing",
}

EXPECTED_S: Final[dict[StepName, float]] = {
    "imu": 2 * STILL_S + TURN_S + 1.5,
    "gyro": 4.0,
    "loop": 2.0,
}
"""About how long each step takes when nobody has to press Done (the progress bar's scale)."""

TICK_S: Final = 0.2
"""How often the pages hear of a running step (its progress, the live tilt)."""

PAGE_CLOSED: Final = "the page that ran it closed"


@dataclass(frozen=True, slots=True)
class SetupState:
    """What every Setup tab shows.

    Attributes
    ----------
    running : StepName or None
        The step in progress.
    owner : int or None
        The client whose page started it.
    elapsed_s : float
        How long it has run.
    waiting_for_page : bool
        It waits for its page's Done (the progress bar cannot tell how long).
    results : mapping
        The last result of each step that reached a verdict.
    stopped : mapping
        Each step that was refused or stopped since its last verdict, and the line why.
    found : MountFinding or None
        The IMU mounting the last IMU step found.
    tilt_line : str
        The tilt the raw accelerometer gives now (while a step runs, and after the IMU step).

    """

    running: StepName | None = None
    owner: int | None = None
    elapsed_s: float = 0.0
    waiting_for_page: bool = False
    results: Mapping[StepName, StepResult] = field(default_factory=dict)
    stopped: Mapping[StepName, str] = field(default_factory=dict)
    found: MountFinding | None = None
    tilt_line: str = ""

    @property
    def wiring(self) -> dict[str, str | bool]:
        """The ``[wiring]`` keys what was found adds up to.

        Never ``confirmed``: this runner does not check the motors and encoders.
        """
        return {} if self.found is None else {"imu_mount": self.found.mount.name}


class _CancellableWatch(TelemetryWatch):
    """A ``TelemetryWatch`` whose waits end with ``StepCancelled`` once the run is cancelled."""

    def __init__(self, cancelled: Callable[[], str | None]) -> None:
        super().__init__()
        self._cancelled = cancelled

    def _check(self) -> None:
        reason = self._cancelled()
        if reason is not None:
            raise StepCancelled(reason)

    def collect(
        self, seconds: float, *, fresh: bool = True, timeout_s: float | None = None
    ) -> list[Sample]:
        """As ``TelemetryWatch.collect``, checked for a cancel before and after."""
        self._check()
        samples = super().collect(seconds, fresh=fresh, timeout_s=timeout_s)
        self._check()
        return samples

    def wait_latest(self, *, timeout_s: float) -> Sample:
        """As ``TelemetryWatch.wait_latest``, checked for a cancel first."""
        self._check()
        return super().wait_latest(timeout_s=timeout_s)


class _CancellableHand:
    """A hand that stops the step at its next move once the run is cancelled."""

    def __init__(self, hand: Hand, cancelled: Callable[[], str | None]) -> None:
        # Any: it passes on every move a hand has, also those the steps' Hand gains later
        self._hand: Any = hand
        self._cancelled = cancelled

    def _check(self) -> None:
        reason = self._cancelled()
        if reason is not None:
            raise StepCancelled(reason)

    def stand_upright(self) -> None:
        self._check()
        self._hand.stand_upright()

    def tilt_forward(self, tilt_deg: float) -> None:
        self._check()
        self._hand.tilt_forward(tilt_deg)

    def lift_wheels(self) -> None:
        self._check()
        self._hand.lift_wheels()

    def guide_on_floor(self) -> bool:
        self._check()
        return bool(self._hand.guide_on_floor())

    def roll_forward(self) -> None:
        self._check()
        self._hand.roll_forward()


@dataclass(slots=True)
class _Run:
    steps: tuple[StepName, ...]
    owner: int
    page_hand: PageHand | None
    started: float = field(default_factory=time.monotonic)
    step: StepName | None = None
    step_started: float = field(default_factory=time.monotonic)
    cancel_reason: str | None = None


class SetupRunner:
    """Bring-up for one station: runs steps on a worker thread, one at a time.

    Parameters
    ----------
    session : Session
        The station's connected robot.
    sim_robot : callable or None
        The station's simulated robot now (``None``: a real robot, or none running).
        With one the scenario hand moves it and nobody presses Done.
    robot_path : Path or None
        The robot file Write changes (``None``: no file known, Write is refused).

    """

    def __init__(
        self,
        session: Session,
        *,
        sim_robot: Callable[[], SimulatedRobot | None] | None = None,
        robot_path: Path | None = None,
    ) -> None:
        self._session = session
        self._sim_robot = sim_robot
        self.robot_path = robot_path
        self._lock = threading.Lock()
        self._run: _Run | None = None
        self._results: dict[StepName, StepResult] = {}
        self._stopped: dict[StepName, str] = {}
        self._found: MountFinding | None = None
        self._subscribers: dict[int, Callable[[SetupState], None]] = {}
        self._thread: threading.Thread | None = None

    @property
    def simulated(self) -> bool:
        """The station's robot is simulated (its scenario hand moves it, no Done to press)."""
        return self._sim_robot is not None

    # -- pages -------------------------------------------------------------------------

    def subscribe(self, client_id: int, callback: Callable[[SetupState], None]) -> None:
        """Tell ``callback`` every change (from the worker thread); once at once."""
        with self._lock:
            self._subscribers[client_id] = callback
        callback(self.state())

    def unsubscribe(self, client_id: int) -> None:
        """The page is gone: stop telling it, and stop the step it started."""
        with self._lock:
            self._subscribers.pop(client_id, None)
        self.cancel(client_id, PAGE_CLOSED)

    def state(self) -> SetupState:
        """What the pages show now."""
        with self._lock:
            return self._state_locked()

    def _state_locked(self) -> SetupState:
        run = self._run
        now = time.monotonic()
        return SetupState(
            running=run.step if run is not None else None,
            owner=run.owner if run is not None else None,
            elapsed_s=now - run.step_started if run is not None else 0.0,
            waiting_for_page=run is not None and run.page_hand is not None,
            results=dict(self._results),
            stopped=dict(self._stopped),
            found=self._found,
            tilt_line=self._tilt_line() if run is not None or self._found is not None else "",
        )

    # -- running -----------------------------------------------------------------------

    def start(
        self, steps: tuple[StepName, ...], client_id: int, page_hand: PageHand | None
    ) -> str | None:
        """Start ``steps`` in order for ``client_id``'s page; the reason when refused.

        ``page_hand`` asks the user on that page; it is not used when a simulated robot
        is there to move.
        """
        hand = None if self.simulated else page_hand
        with self._lock:
            if self._run is not None:
                where = "this page" if self._run.owner == client_id else "another page"
                return f"a step is running on {where}"
            if not self.simulated and page_hand is None:
                return "no hand to move the robot"
            self._run = _Run(steps=steps, owner=client_id, page_hand=hand)
            thread = threading.Thread(target=self._work, name="bringup-step", daemon=True)
            self._thread = thread
        thread.start()
        self._notify()
        return None

    def cancel(self, client_id: int, reason: str = "cancelled on the page") -> None:
        """Stop the run ``client_id``'s page started (nothing when it started none)."""
        with self._lock:
            run = self._run
            if run is None or run.owner != client_id or run.cancel_reason is not None:
                return
            run.cancel_reason = reason
        if run.page_hand is not None:
            run.page_hand.cancel(reason)

    def close(self, timeout_s: float = 10.0) -> None:
        """The station closes: stop whatever runs, from any page, and wait for the worker."""
        with self._lock:
            run = self._run
            self._subscribers.clear()
        if run is not None:
            self.cancel(run.owner, "the station closed")
            self.wait_idle(timeout_s)

    def wait_idle(self, timeout_s: float) -> bool:
        """Wait for the worker to end its run (tests, the station's close)."""
        thread = self._thread
        if thread is not None:
            thread.join(timeout_s)
        return self._run is None

    def _cancelled(self) -> str | None:
        run = self._run
        return None if run is None else run.cancel_reason

    def _work(self) -> None:
        run = self._run
        assert run is not None
        watch = _CancellableWatch(self._cancelled)
        ticker_stop = threading.Event()
        ticker = threading.Thread(target=self._tick, args=(ticker_stop,), daemon=True)
        self._session.add_listener(watch)
        ticker.start()
        try:
            for step in run.steps:
                with self._lock:
                    run.step, run.step_started = step, time.monotonic()
                self._notify()
                if not self._run_step(run, step, watch):
                    break
        finally:
            ticker_stop.set()
            self._session.remove_listener(watch)
            with self._lock:
                self._run = None
            self._notify()

    def _run_step(self, run: _Run, step: StepName, watch: TelemetryWatch) -> bool:
        """One step; ``False`` when it was refused or stopped (Run all goes no further)."""
        hand: Hand | None = None
        try:
            # the steps' own rule, for the loop step too (it does not check it itself)
            refuse_armed(self._session)
            hand = self._hand(run)
            checked = _CancellableHand(hand, self._cancelled)
            if step == "imu":
                result, found = imu_step(self._session, watch, checked)
                with self._lock:
                    self._found = found
            elif step == "gyro":
                result = calibrate_step(self._session, watch, checked)
            else:
                result = loop_timing_step(self._session, watch)
        except GroundstationError as exc:  # refused, stopped, the robot or simulator gone
            if isinstance(hand, SimHand):
                self._put_upright(hand)
            return self._stop(step, str(exc))
        except Exception:  # a bug must not leave the station's bring-up locked
            logger.exception("bring-up step %s", step)
            return self._stop(step, "the step failed inside the station (see its log)")
        with self._lock:
            self._results[step] = result
            self._stopped.pop(step, None)
        return True

    def _stop(self, step: StepName, line: str) -> bool:
        with self._lock:
            self._stopped[step] = line
            self._results.pop(step, None)
        return False

    def _hand(self, run: _Run) -> Hand:
        if self._sim_robot is None:
            assert run.page_hand is not None
            return run.page_hand
        robot = self._sim_robot()
        if robot is None:
            raise BringupError("the simulator is restarting: run the step again in a moment")
        return SimHand(robot)

    @staticmethod
    def _put_upright(hand: SimHand) -> None:
        # a step stopped mid-turn leaves the simulated robot held tilted
        with contextlib.suppress(SimError, OSError):  # a dead simulator: its supervisor says so
            hand.stand_upright()

    def _tick(self, stop: threading.Event) -> None:
        while not stop.wait(TICK_S):
            self._notify()

    def _notify(self) -> None:
        with self._lock:
            state = self._state_locked()
            subscribers = list(self._subscribers.values())
        for callback in subscribers:
            try:
                callback(state)
            except Exception:  # one page's trouble must not stop the step or the other pages
                logger.exception("bring-up: a Setup tab could not be updated")

    # -- the tilt ----------------------------------------------------------------------

    def _tilt_line(self) -> str:
        latest = self._session.latest()
        if latest is None:
            return ""
        applied = self._session.params_state().applied
        # before the robot has reported its parameters: the firmware's default mounting
        current = STANDARD if applied is None else MOUNTS_BY_CODE[int(applied.imu_mount)]
        sample = (float(latest.ax), float(latest.ay), float(latest.az), 0.0, 0.0, 0.0)
        parts = [f"{_tilt_deg(current, sample):+.1f} deg as mounted now ({current.name})"]
        if self._found is not None and self._found.mount.code != current.code:
            found = self._found.mount
            parts.append(f"{_tilt_deg(found, sample):+.1f} deg as found ({found.name})")
        return "tilt from the raw accelerometer: " + ", ".join(parts)

    # -- the robot file ----------------------------------------------------------------

    def write(self) -> str:
        """Write what was found into the robot file's ``[wiring]``; one line either way."""
        from groundstation.bringup.robot_file import write_wiring

        with self._lock:
            busy = self._run is not None
            wiring = self._state_locked().wiring
        if self.robot_path is None:
            return "no robot file: start the station with --robot FILE to write one"
        if busy:
            return "a step is running: write when it has ended"
        if not wiring:
            return "nothing found to write yet: run the IMU step first"
        try:
            write_wiring(self.robot_path, wiring)
        except (RobotFileError, OSError) as exc:
            return f"not written: {exc}"
        found = ", ".join(f"{key} = {value!r}" for key, value in wiring.items())
        return (
            f"wrote [wiring] {found} to {self.robot_path} "
            "(the station gives it to the robot when it next connects)"
        )


def _tilt_deg(mount: ImuMount, chip_sample: tuple[float, ...]) -> float:
    """The firmware's accelerometer tilt, ``atan2(ax, az)`` in the robot frame (deg)."""
    robot = mount.to_robot((chip_sample[0], chip_sample[1], chip_sample[2], 0.0, 0.0, 0.0))
    return math.degrees(math.atan2(robot[0], robot[2]))
