"""A headless run of the simulated robot through the station's session.

``run_headless`` starts the simulated robot described by a robot file,
connects a ``Session`` (and a ``Recorder`` when asked), applies the gains
designed from the file's weights once the robot is ready (and reports them),
arms it, applies each push
at its robot time, reports once per second and returns a summary: frames,
lost frames, and the run's tilt numbers. Those are the recording summary's
(``groundstation.record.summary``, defined in ``record/overview.py``), read
back from the run's recording (a temporary one without ``--record``), so
that this summary and ``groundstation inspect`` of its file never disagree:
the settling time, the steady tilt after the release, each push's recovery
and max tilt, all on the simulator's true tilt (which the recording holds). It is the body of
``groundstation sim --headless``.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
import tempfile
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from groundstation.errors import SimError
from groundstation.listener import SimTruth, StationEvent
from groundstation.record.overview import SETTLE_BAND_DEG, STEADY_AFTER_S, TILT_FROM_TRUTH
from protocol.messages import Telemetry
from protocol.spec import MODE_NAMES, Fault, Mode

if TYPE_CHECKING:
    from groundstation.design.lqr import LqrDesign
    from groundstation.link.stats import LinkStats
    from groundstation.record import Recorder
    from groundstation.record.summary import SessionSummary
    from groundstation.robot import Robot
    from groundstation.session import Session
    from groundstation.sim._robot import SimulatedRobot
    from protocol.codec import Received
    from protocol.messages import Params

__all__ = [
    "HeadlessSummary",
    "MotorModel",
    "Push",
    "PushOutcome",
    "design_for_sim",
    "recording_metadata",
    "run_headless",
]

MotorModel = Literal["dc", "ideal_force"]
"""How the simulator drives the wheels: DC gear motors (a robot that could exist) or the
paper's exact force on a cart (for comparisons with the paper)."""

_log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Push:
    """A push (instant change of phi_dot) at robot time ``t_s`` (the MCU clock, s)."""

    t_s: float
    rate_rad_s: float

    @classmethod
    def parse(cls, text: str) -> Push:
        """Parse ``T:RATE`` (seconds, rad/s), e.g. ``6:1.0``.

        Raises
        ------
        SimError
            Not two numbers separated by a colon, or a negative time.

        """
        head, sep, tail = text.partition(":")
        try:
            if not sep:
                raise ValueError(text)
            push = cls(float(head), float(tail))
        except ValueError:
            raise SimError(f"a push is T:RATE (s:rad/s), got {text!r}") from None
        if push.t_s < 0 or not math.isfinite(push.t_s) or not math.isfinite(push.rate_rad_s):
            raise SimError(f"a push needs a finite time >= 0 and rate, got {text!r}")
        return push


@dataclass(frozen=True, slots=True)
class PushOutcome:
    """What one push did: when (robot time, s), how hard, and how long until recovered.

    ``recovery_s``, ``max_tilt_deg`` and ``ended`` are the recording summary's push
    recovery (``record/overview.py``): from the push to |tilt| < 1 deg for good.
    """

    t_s: float
    rate_rad_s: float
    recovery_s: float | None  # None: not recovered before the next push or the end
    max_tilt_deg: float
    ended: str = "end"  # what closed its window: push, disarm, fault, end (not_armed)


@dataclass(frozen=True, slots=True)
class HeadlessSummary:
    """The end of a headless run; the tilt numbers are the recording summary's."""

    frames: int
    lost: int
    crc_errors: int
    released_t_s: float | None
    max_tilt_after_settling_deg: float | None
    """The steady tilt: largest |tilt| from 3 s after arming to the first push (or end)."""
    pushes: tuple[PushOutcome, ...]
    final_mode: str
    final_fault: str
    x_drift_m: float
    recording: Path | None
    position_hold: bool = False
    settling_time_s: float | None = None
    """From arming to |tilt| < 1 deg for good (held >= 0.5 s) before the first push."""
    release_ended: str = "end"  # what closed the release's window
    tilt_source: str | None = None  # which tilt the numbers use (the recording summary's)

    def lines(self) -> list[str]:
        """The summary as short human-readable lines, each saying what its number is."""
        out = [
            f"frames {self.frames}, lost {self.lost}, crc errors {self.crc_errors}",
            f"final mode {self.final_mode}, fault {self.final_fault}",
        ]
        if self.tilt_source == TILT_FROM_TRUTH:
            out.append("tilt below: the simulator's true tilt, as `groundstation inspect` reads it")
        until = "the first push" if self.release_ended == "push" else f"the {self.release_ended}"
        settled = (
            f"settled {self.settling_time_s:.3f} s after arming"
            if self.settling_time_s is not None
            else "not settled"
        )
        out.append(f"release: {settled} (|tilt| < {SETTLE_BAND_DEG:g} deg for good)")
        if self.max_tilt_after_settling_deg is not None:
            out.append(
                f"steady tilt: within {self.max_tilt_after_settling_deg:.2f} deg from "
                f"{STEADY_AFTER_S:g} s after arming until {until} (largest |tilt|)"
            )
        for p in self.pushes:
            rec = (
                f"not recovered ({p.ended})"
                if p.recovery_s is None
                else f"recovered in {p.recovery_s:.3f} s"
            )
            out.append(
                f"push {p.rate_rad_s:g} rad/s at t={p.t_s:.3f} s (robot clock): {rec}, "
                f"max tilt {p.max_tilt_deg:.2f} deg until the next push or the end"
            )
        why = "position hold" if self.position_hold else "the 2-state law does not hold x"
        out.append(f"wheel drift: {self.x_drift_m:+.2f} m ({why})")
        if self.recording is not None:
            out.append(f"recorded to {self.recording}")
        return out


class _Collector:
    """A SessionListener that keeps what the summary needs."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.latest: Telemetry | None = None
        self.ready = threading.Event()
        self.truth: list[SimTruth] = []
        self.stats: LinkStats | None = None

    def on_received(self, t_ns: int, received: Received) -> None:
        message = received.message
        if isinstance(message, Telemetry):
            with self.lock:
                self.latest = message
            if message.mode == Mode.READY:
                self.ready.set()

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        _log.debug("event %s", event)

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        self.stats = stats

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        self.truth.append(truth)


def _progress_line(t: float, latest: Telemetry, collector: _Collector) -> str:
    stats = collector.stats
    phi = collector.truth[-1].phi_deg if collector.truth else math.nan
    frames, lost = (stats.frames, stats.lost) if stats else (0, 0)
    mode = MODE_NAMES.get(Mode(latest.mode), str(latest.mode))
    return (
        f"t={t:6.1f} s  {mode}  tilt {phi:+6.2f} deg  kf {latest.kf_angle_deg:+6.2f} deg"
        f"  frames {frames}  lost {lost}"
    )


def _drive(
    robot: SimulatedRobot,
    session: Session,
    collector: _Collector,
    *,
    plan: list[Push],
    end_s: float,
    progress: Callable[[str], None] | None,
) -> list[tuple[float, float]]:
    """Apply the pushes at their robot times until end_s; returns (sim time, rate) of each."""
    done: list[tuple[float, float]] = []
    next_report = -math.inf
    stall = time.monotonic() + 30.0
    last_t = -1.0
    while True:
        with collector.lock:
            latest = collector.latest
        t = latest.t_us * 1e-6 if latest is not None else 0.0
        if t != last_t:
            last_t, stall = t, time.monotonic() + 30.0
        elif time.monotonic() > stall:
            raise SimError("no telemetry from the simulated robot for 30 s")
        if t >= end_s:
            return done
        while plan and t >= plan[0].t_s:
            push = plan.pop(0)
            reply = robot.request(f"push {push.rate_rad_s!r}")
            done.append((float(reply["t"]), push.rate_rad_s))
            session.emit("info", "sim", "push", f"push {push.rate_rad_s:g} rad/s")
        if progress is not None and latest is not None and t >= next_report:
            next_report = math.floor(t) + 1.0
            progress(_progress_line(t, latest, collector))
        time.sleep(0.005)


def _summarise(
    collector: _Collector,
    stats: LinkStats,
    recorded: SessionSummary,
    *,
    released: float,
    done: list[tuple[float, float]],
    record: Path | None,
) -> HeadlessSummary:
    """The run's summary: the link's counts, and the recording summary's tilt numbers."""
    truth = collector.truth
    recoveries = recorded.push_recoveries
    if len(recoveries) != len(done):  # each push is one sim.push line: cannot differ
        _log.warning("%d pushes made, %d in the recording", len(done), len(recoveries))
    outcomes = tuple(
        PushOutcome(t, rate, r["recovery_time_s"], r["max_tilt_deg"], r["ended"])
        for (t, rate), r in zip(done, recoveries, strict=False)
    )
    first = recorded.releases[0] if recorded.releases else None
    final = collector.latest
    return HeadlessSummary(
        frames=stats.frames,
        lost=stats.lost,
        crc_errors=stats.crc_errors,
        released_t_s=released,
        max_tilt_after_settling_deg=recorded.steady_tilt_deg,
        pushes=outcomes,
        final_mode=MODE_NAMES.get(Mode(final.mode), str(final.mode)) if final else "none",
        final_fault=Fault(final.fault).name.lower() if final else "none",
        x_drift_m=truth[-1].x_m if truth else 0.0,
        recording=record,
        settling_time_s=recorded.settling_time_s,
        release_ended=str(first["ended"]) if first is not None else "end",
        tilt_source=recorded.tilt_source,
    )


def _read_back(recorder: Recorder) -> SessionSummary:
    """The summary of the run's finished recording (its tilt numbers are the summary's)."""
    from groundstation.record import open_recording
    from groundstation.record.summary import summarize

    if recorder.failure is not None:
        raise SimError(f"the run's recording failed: {recorder.failure}")
    with open_recording(recorder.path) as recording:
        return summarize(recording)


def design_for_sim(robot: Robot, motor_model: MotorModel) -> LqrDesign:
    """The gains a simulated ``robot`` runs: its file's weights on the model it is simulated as.

    DC motors make the wheeled robot (the motors' reaction turns the body); the ideal
    force source is the paper's cart-pendulum, whose design reproduces the paper's K.
    """
    from groundstation.design.robot_design import design_for_robot

    return design_for_robot(robot, model="wheeled" if motor_model == "dc" else "cart")


def recording_metadata(
    robot: Robot, motor_model: MotorModel, **options: object
) -> dict[str, dict[str, str]]:
    """The metadata records of a simulated session: ``robot`` (the file) and ``sim``."""
    sim = {"motor_model": motor_model, **{k: str(v) for k, v in options.items()}}
    return {"robot": {"name": robot.name, "toml": robot.toml_text}, "sim": sim}


def _gains_line(design: LqrDesign) -> str:
    gains = ", ".join(f"{k} {v:.4g}" for k, v in zip(design.gain_fields, design.K, strict=True))
    return f"gains from the robot file ({design.model.dynamics} model): {gains}"


def _apply_before_arming(session: Session, collector: _Collector, params: Params) -> None:
    """Send the robot file's set and wait until the robot is READY under it.

    A set with another IMU mounting makes the robot calibrate again (its filter learnt
    the old axes), so ARM waits for a READY frame sent after the set's acknowledgement.
    """
    applied = session.set_params(params, timeout_s=5.0)
    if not applied.ok:
        raise SimError(f"the robot file's parameters were refused: {applied.reason}")
    collector.ready.clear()
    if not collector.ready.wait(30.0):
        raise SimError("the simulated robot did not become ready after its parameters")


def run_headless(
    *,
    duration_s: float,
    pushes: Sequence[Push] = (),
    tilt_deg: float = 5.0,
    seed: int = 1,
    record: Path | None = None,
    elf: Path | None = None,
    fast: bool = False,
    progress: Callable[[str], None] | None = None,
    robot_file: Robot | None = None,
    motor_model: MotorModel = "dc",
) -> HeadlessSummary:
    """Run the simulated robot for ``duration_s`` robot seconds after arming.

    Parameters
    ----------
    duration_s
        Robot time to run after the ARM command (s).
    pushes
        Pushes at robot (MCU clock) times; applied in time order.
    tilt_deg, seed
        Initial tilt (held until armed) and noise seed.
    record
        Record the session to this ``.mcap`` file (with ``/sim/truth``); without it
        the run is recorded to a temporary file, deleted after its summary is read.
    elf
        Firmware ELF (default ``firmware/build/robot.elf``).
    fast
        Free running instead of real time.
    progress
        Called with one line per robot second (and once with the gains applied).
    robot_file
        The robot to simulate (default: the paper's robot file).
    motor_model
        ``"dc"`` (default): DC gear motors; ``"ideal_force"``: the paper's exact force.

    Raises
    ------
    SimError
        The simulator or the robot did not come up, or the gains or ARM were refused.

    """
    from groundstation.design.robot_design import robot_models
    from groundstation.record import Recorder
    from groundstation.robot import load_robot
    from groundstation.robot.firmware_params import params_for_robot
    from groundstation.session import Session, SessionOptions
    from groundstation.sim._robot import SimConfig, SimulatedRobot

    if duration_s <= 0:
        raise SimError(f"--duration must be > 0 s, got {duration_s:g}")
    described = robot_file if robot_file is not None else load_robot()
    design = design_for_sim(described, motor_model)
    params = params_for_robot(described, design, drive=motor_model)
    config = SimConfig.from_robot(
        described, motor_model=motor_model, seed=seed, tilt_deg=tilt_deg, speed=0.0 if fast else 1.0
    )
    plan = sorted(pushes, key=lambda p: p.t_s)
    collector = _Collector()
    dynamics = design.model.dynamics
    checks = SessionOptions(robot_models=robot_models(described, dynamics))
    with contextlib.ExitStack() as scratch, SimulatedRobot(elf, config=config) as robot:
        path = record
        if path is None:  # the summary is the recording's: record to a scratch file
            folder = scratch.enter_context(tempfile.TemporaryDirectory(prefix="gs-headless-"))
            path = Path(folder) / "run.mcap"
        session = Session(robot.port, options=checks)
        recorder = Recorder(
            path,
            {"sim": {"seed": seed, "tilt_deg": tilt_deg}},
            metadata=recording_metadata(described, motor_model, seed=seed, tilt_deg=tilt_deg),
        )
        try:
            session.add_listener(recorder)
            session.add_listener(collector)
            session.start()
            robot.on_truth(lambda t: session.feed_truth(time.time_ns(), t), 100.0)
            if not collector.ready.wait(60.0):
                raise SimError("the simulated robot did not become ready within 60 s")
            _apply_before_arming(session, collector, params)
            if progress is not None:
                progress(_gains_line(design))
            armed = session.arm()
            if not armed.ok:
                raise SimError(f"ARM refused: {armed.reason}")
            released = float(robot.wait_event("released", timeout_s=30.0)["t"])
            latest = collector.latest
            end_s = (latest.t_us * 1e-6 if latest is not None else released) + duration_s
            done = _drive(robot, session, collector, plan=plan, end_s=end_s, progress=progress)
        finally:
            session.close()
            recorder.close()
        summary = _summarise(
            collector, session.link_stats(), _read_back(recorder), released=released, done=done,
            record=record,
        )  # fmt: skip
        return dataclasses.replace(summary, position_hold="k_x" in design.gain_fields)
