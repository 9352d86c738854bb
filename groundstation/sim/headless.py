"""A headless run of the simulated robot through the station's session.

``run_headless`` starts the simulated robot described by a robot file,
connects a ``Session`` (and a ``Recorder`` when asked), applies the gains
designed from the file's weights once the robot is ready (and reports them),
arms it, applies each push
at its robot time, reports once per second and returns a summary: frames,
lost frames, the largest tilt after settling, and the recovery time after
each push (from the simulator's true angle, |phi| < 1 deg for good). It is
the body of ``groundstation sim --headless``.
"""

from __future__ import annotations

import dataclasses
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Literal

from groundstation.errors import SimError
from groundstation.listener import SimTruth, StationEvent
from protocol.messages import Telemetry
from protocol.spec import MODE_NAMES, Fault, Mode

if TYPE_CHECKING:
    from groundstation.design.lqr import LqrDesign
    from groundstation.link.stats import LinkStats
    from groundstation.robot import Robot
    from groundstation.session import Session
    from groundstation.sim._robot import SimulatedRobot
    from protocol.codec import Received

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

RECOVERED_DEG = 1.0
"""A push is recovered once |phi| stays below this (deg)."""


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
    """What one push did: when (robot time, s), how hard, and how long until recovered."""

    t_s: float
    rate_rad_s: float
    recovery_s: float | None  # None: not recovered before the next push or the end
    max_tilt_deg: float


@dataclass(frozen=True, slots=True)
class HeadlessSummary:
    """The end of a headless run."""

    frames: int
    lost: int
    crc_errors: int
    released_t_s: float | None
    max_tilt_after_settling_deg: float | None
    pushes: tuple[PushOutcome, ...]
    final_mode: str
    final_fault: str
    x_drift_m: float
    recording: Path | None
    position_hold: bool = False

    def lines(self) -> list[str]:
        """The summary as short human-readable lines."""
        out = [
            f"frames {self.frames}, lost {self.lost}, crc errors {self.crc_errors}",
            f"final mode {self.final_mode}, fault {self.final_fault}",
        ]
        if self.max_tilt_after_settling_deg is not None:
            out.append(f"max tilt after settling: {self.max_tilt_after_settling_deg:.2f} deg")
        for p in self.pushes:
            rec = "not recovered" if p.recovery_s is None else f"recovered in {p.recovery_s:.3f} s"
            out.append(
                f"push {p.rate_rad_s:g} rad/s at t={p.t_s:.3f} s: {rec}"
                f" (max tilt {p.max_tilt_deg:.2f} deg)"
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


def _recovery(truth: list[SimTruth], start_s: float, end_s: float) -> tuple[float | None, float]:
    window = [s for s in truth if start_s <= s.t_sim_s <= end_s]
    if not window:
        return None, math.nan
    peak = max(abs(s.phi_deg) for s in window)
    out = [s.t_sim_s for s in window if abs(s.phi_deg) >= RECOVERED_DEG]
    if not out:
        return 0.0, peak
    if out[-1] >= window[-1].t_sim_s - 0.05:
        return None, peak  # still out when the window ends
    return out[-1] - start_s, peak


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
    *,
    released: float,
    settle_s: float,
    done: list[tuple[float, float]],
    end_s: float,
    record: Path | None,
) -> HeadlessSummary:
    truth = collector.truth
    first_push = done[0][0] if done else math.inf
    settled = [
        abs(s.phi_deg) for s in truth if released + settle_s <= s.t_sim_s < min(first_push, end_s)
    ]
    outcomes = []
    for i, (t_push, rate) in enumerate(done):
        until = done[i + 1][0] if i + 1 < len(done) else end_s
        rec, peak = _recovery(truth, t_push, until)
        outcomes.append(PushOutcome(t_push, rate, rec, peak))
    final = collector.latest
    return HeadlessSummary(
        frames=stats.frames,
        lost=stats.lost,
        crc_errors=stats.crc_errors,
        released_t_s=released,
        max_tilt_after_settling_deg=max(settled) if settled else None,
        pushes=tuple(outcomes),
        final_mode=MODE_NAMES.get(Mode(final.mode), str(final.mode)) if final else "none",
        final_fault=Fault(final.fault).name.lower() if final else "none",
        x_drift_m=truth[-1].x_m if truth else 0.0,
        recording=record,
    )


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


def run_headless(
    *,
    duration_s: float,
    pushes: Sequence[Push] = (),
    tilt_deg: float = 5.0,
    seed: int = 1,
    record: Path | None = None,
    elf: Path | None = None,
    fast: bool = False,
    settle_s: float = 3.0,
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
        Record the session to this ``.mcap`` file (with ``/sim/truth``).
    elf
        Firmware ELF (default ``firmware/build/robot.elf``).
    fast
        Free running instead of real time.
    settle_s
        "Max tilt after settling" starts this long after the release.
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
    recorder = None
    dynamics = design.model.dynamics
    checks = SessionOptions(robot_models=robot_models(described, dynamics))
    with SimulatedRobot(elf, config=config) as robot:
        session = Session(robot.port, options=checks)
        try:
            if record is not None:
                from groundstation.record import Recorder

                recorder = Recorder(
                    record,
                    {"sim": {"seed": seed, "tilt_deg": tilt_deg}},
                    metadata=recording_metadata(
                        described, motor_model, seed=seed, tilt_deg=tilt_deg
                    ),
                )
                session.add_listener(recorder)
            session.add_listener(collector)
            session.start()
            robot.on_truth(lambda t: session.feed_truth(time.time_ns(), t), 100.0)
            if not collector.ready.wait(60.0):
                raise SimError("the simulated robot did not become ready within 60 s")
            applied = session.set_params(params, timeout_s=5.0)
            if not applied.ok:
                raise SimError(f"the robot file's parameters were refused: {applied.reason}")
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
            if recorder is not None:
                recorder.close()
        summary = _summarise(
            collector, session.link_stats(), released=released, settle_s=settle_s,
            done=done, end_s=end_s, record=record,
        )  # fmt: skip
        return dataclasses.replace(summary, position_hold="k_x" in design.gain_fields)
