"""The paper's tuning experiment, automated: every candidate on the simulated robot.

For each candidate ``(Q11, Q22, R)``: design K with
``groundstation.design.lqr.design_lqr`` on the robot file's 2-state model (the
wheeled robot on DC motors; with the ideal force source the paper's
cart-pendulum, whose continuous LQR gives the K columns of Tables 2 and 3),
start the simulated robot of that robot file
(the real firmware ELF in simavr) held at the same release tilt with the same
noise seed, connect a ``Session``, record it with the ``Recorder``, apply the
gains with PARAM_SET (and wait for the PARAM_ACK), ARM (the harness lets go
when the motors first drive: the release), push the body at the same time
after the release (``phi_dot += push_rad_s``, logged as ``sim.push``), and
stop ``duration_s`` after the release.

The numbers are computed from the recording, on the robot's own clock
(``t_mcu_us``; in fast mode the station's clock runs faster than the
simulated one), with the definitions the recorder's overview uses
(``groundstation.record.overview``: 1 deg band held 0.5 s, fed to the same
``OverviewBuilder``):

- J: the robot's own J at the end of the run (J restarts at ARM, so it
  covers the release, the push and the recovery), like the paper's measured J.
- settling time: from the release to the start of the last in-band stretch
  before the push.
- push recovery: from the push to the start of the last in-band stretch
  before the end.
- first in band: the start of the first in-band stretch held 0.5 s, even if
  the robot leaves the band later (``first_settle_s``).

A run that stops early (a fault, a disarm) is measured over its armed
stretch, as if it ended there; ``outcome`` says what stopped it.

Disturbance script timing: the push is sent when the station sees the first
frame past the scheduled time, so it lands a few ms (robot time) late; the
push time in the table is the simulator's own, and recovery counts from it.
"""

from __future__ import annotations

import csv
import io
import itertools
import logging
import math
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Final

import numpy as np

from groundstation.design.lqr import LqrDesign, design_lqr
from groundstation.errors import DesignError, GroundstationError, SimError
from groundstation.link.stats import LinkStats
from groundstation.listener import SimTruth, StationEvent
from groundstation.record.overview import SETTLE_BAND_DEG, SETTLE_HOLD_S, OverviewBuilder
from groundstation.review.timeline import MODE_NAMES, Window, open_review
from protocol.codec import Received
from protocol.messages import Params, Telemetry
from protocol.spec import Fault, Mode

if TYPE_CHECKING:
    from groundstation.robot import Robot
    from groundstation.session import Session
    from groundstation.sim import SimConfig, SimulatedRobot
    from groundstation.sim.headless import MotorModel

__all__ = [
    "PAPER_CANDIDATES",
    "PAPER_J",
    "Candidate",
    "SweepConfig",
    "SweepProgress",
    "SweepRow",
    "csv_text",
    "grid",
    "markdown_table",
    "parse_values",
    "run_candidate",
    "run_sweep",
    "svg_plot",
]

_log = logging.getLogger(__name__)
_NS: Final = 1_000_000_000


@dataclass(frozen=True, slots=True)
class Candidate:
    """One set of LQR weights."""

    q11: float
    q22: float
    r: float

    @property
    def name(self) -> str:
        """For file names: ``q1650_q25_r3``."""
        return f"q{self.q11:g}_q{self.q22:g}_r{self.r:g}".replace(".", "p")


PAPER_CANDIDATES: Final = (
    Candidate(1650.0, 25.0, 1.0),
    Candidate(1700.0, 30.0, 1.0),
    Candidate(1750.0, 35.0, 1.0),
    Candidate(1650.0, 25.0, 2.0),
    Candidate(1650.0, 25.0, 3.0),
)
"""The five rows of the paper's Tables 2 and 3."""

PAPER_J: Final[dict[Candidate, float]] = dict(
    zip(PAPER_CANDIDATES, (1656.6, 1665.05, 1740.2, 1818.19, 1365.86), strict=True)
)
"""The J the paper measured on the real robot (for reference beside the simulated J)."""


def parse_values(text: str, name: str) -> list[float]:
    """``"1650,1700"`` -> ``[1650.0, 1700.0]``; a one-line ``DesignError`` otherwise."""
    values: list[float] = []
    for part in text.split(","):
        item = part.strip()
        if not item:
            continue
        try:
            value = float(item)
        except ValueError:
            raise DesignError(f"--{name}: {item!r} is not a number") from None
        if not math.isfinite(value):
            raise DesignError(f"--{name}: {item!r} is not finite")
        values.append(value)
    if not values:
        raise DesignError(f"--{name}: give at least one value (comma-separated)")
    return values


def grid(q11: Sequence[float], q22: Sequence[float], r: Sequence[float]) -> list[Candidate]:
    """The cartesian product, Q11 slowest (3 x 3 x 3 values give 27 candidates)."""
    return [Candidate(a, b, c) for a, b, c in itertools.product(q11, q22, r)]


@dataclass(frozen=True, slots=True)
class SweepConfig:
    """The run every candidate gets.

    Attributes
    ----------
    out_dir : Path
        Recordings (``run-NN-<candidate>.mcap``) and the table/plot files.
    duration_s : float
        Run length after the release (robot time).
    push_at_s : float
        Push this long after the release (the paper pushed at 25.074 s); None: no push.
    push_rad_s : float
        The push: an instant change of phi_dot (rad/s).
    tilt_deg : float
        Release tilt (the harness holds the body there until the motors drive).
    seed : int
        Noise seed of the simulator (equal seeds give equal sensor noise).
    fast : bool
        Run the simulator as fast as the CPU allows (``speed = 0``).
    elf : Path or None
        Firmware ELF (default ``firmware/build/robot.elf``).
    ready_timeout_s : float
        Wall time to wait for the robot's calibration (READY).
    robot : Robot or None
        The robot file to simulate (default: the paper's robot).
    motor_model : {"dc", "ideal_force"}
        DC gear motors (the designs on the wheeled model), or the paper's exact force
        (the designs on its cart-pendulum: the paper's experiment).

    """

    out_dir: Path
    duration_s: float = 30.0
    push_at_s: float | None = 25.0
    push_rad_s: float = 3.0
    tilt_deg: float = 5.0
    seed: int = 1
    fast: bool = True
    elf: Path | None = None
    ready_timeout_s: float = 30.0
    robot: Robot | None = None
    motor_model: MotorModel = "dc"

    def check(self) -> None:
        """Refuse settings that cannot make a run (one line)."""
        if not (math.isfinite(self.duration_s) and 0.5 <= self.duration_s <= 3600.0):
            raise DesignError(f"--duration {self.duration_s:g} s: use 0.5 .. 3600 s")
        if self.push_at_s is not None and not 0.0 < self.push_at_s < self.duration_s:
            raise DesignError(
                f"the push at {self.push_at_s:g} s must fall inside the run "
                f"(0 .. {self.duration_s:g} s)"
            )
        if not (math.isfinite(self.push_rad_s) and abs(self.push_rad_s) <= 20.0):
            raise DesignError(f"push {self.push_rad_s:g} rad/s: use -20 .. 20")
        if not (math.isfinite(self.tilt_deg) and abs(self.tilt_deg) <= 10.0):
            raise DesignError(f"release tilt {self.tilt_deg:g} deg: the robot arms within +-10 deg")


@dataclass(frozen=True, slots=True)
class SweepRow:
    """One candidate's result (``None``: not reached in the run)."""

    candidate: Candidate
    k1: float
    k2: float
    J: float | None
    settling_time_s: float | None
    push_recovery_s: float | None
    max_tilt_deg: float | None
    push_t_s: float | None
    """When the push landed, robot time after the release."""
    first_settle_s: float | None
    """Start of the first in-band stretch held ``SETTLE_HOLD_S`` (even if it leaves later)."""
    outcome: str
    """``ok``, or what ended the run early (``fault tilt at 3.2 s``, ``refused: ...``)."""
    file: Path | None
    t_s: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False, compare=False)
    """Robot time after the release of each frame (for the plot)."""
    angle_deg: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False, compare=False)
    j_curve: np.ndarray = field(default_factory=lambda: np.zeros(0), repr=False, compare=False)


@dataclass(frozen=True, slots=True)
class SweepProgress:
    """What the progress bar shows: run ``index`` of ``total`` at ``run_s`` of ``duration_s``."""

    index: int
    total: int
    candidate: Candidate
    run_s: float
    duration_s: float
    row: SweepRow | None = None
    """Set once the run is done."""


ProgressFn = Callable[[SweepProgress], None]


class _Watch:
    """A session listener that follows the robot's clock and mode (session thread)."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.t_us: int | None = None
        self.mode: int | None = None
        self.fault: int = 0
        self.release_us: int | None = None
        self.changed = threading.Condition(self.lock)

    def on_received(self, t_ns: int, received: Received) -> None:
        m = received.message
        if not isinstance(m, Telemetry):
            return
        with self.changed:
            self.t_us = m.t_us
            self.mode = m.mode
            self.fault = m.fault
            if m.mode == Mode.ARMED and self.release_us is None:
                self.release_us = m.t_us
            self.changed.notify_all()

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        """Not needed."""

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        """Not needed."""

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        """Not needed."""

    def wait(self, predicate: Callable[[], bool], timeout_s: float) -> bool:
        with self.changed:
            return self.changed.wait_for(predicate, timeout=timeout_s)


def _design(candidate: Candidate, robot: Robot, motor_model: MotorModel) -> LqrDesign:
    from groundstation.design.robot_design import robot_model

    model = robot_model(robot, 2, "wheeled" if motor_model == "dc" else "cart")
    return design_lqr((candidate.q11, candidate.q22), candidate.r, model=model)


def _sim_config(robot: Robot, config: SweepConfig) -> SimConfig:
    from groundstation.sim import SimConfig

    return SimConfig.from_robot(
        robot,
        motor_model=config.motor_model,
        seed=config.seed,
        tilt_deg=config.tilt_deg,
        speed=0.0 if config.fast else 1.0,
    )


def run_candidate(
    candidate: Candidate,
    config: SweepConfig,
    *,
    index: int = 1,
    total: int = 1,
    progress: ProgressFn | None = None,
) -> SweepRow:
    """Run one candidate on the simulated robot and measure it from its recording.

    Raises
    ------
    SimError, LinkError, RecordError
        The simulator, the link or the recording failed (one line).

    """
    from groundstation.design.robot_design import robot_models
    from groundstation.record import Recorder
    from groundstation.robot import load_robot
    from groundstation.robot.firmware_params import params_for_robot
    from groundstation.robot.geometry import RobotGeometry
    from groundstation.session import Session, SessionOptions
    from groundstation.sim import SimulatedRobot
    from groundstation.sim.headless import recording_metadata

    robot_file = config.robot if config.robot is not None else load_robot()
    try:
        design = _design(candidate, robot_file, config.motor_model)
        k1, k2 = float(design.K[0]), float(design.K[1])
    except DesignError as exc:
        return SweepRow(candidate, math.nan, math.nan, None, None, None, None, None, None,
                        f"refused: {exc}", None)  # fmt: skip
    config.out_dir.mkdir(parents=True, exist_ok=True)
    path = config.out_dir / f"run-{index:02d}-{candidate.name}.mcap"
    watch = _Watch()
    push_us: int | None = None
    outcome = "ok"
    info = {
        "sweep_candidate": {"q11": candidate.q11, "q22": candidate.q22, "r": candidate.r},
        "sweep_gains": {"k1": k1, "k2": k2},
        "sweep_config": {
            "duration_s": config.duration_s,
            "push_at_s": config.push_at_s,
            "push_rad_s": config.push_rad_s,
            "tilt_deg": config.tilt_deg,
            "seed": config.seed,
            "fast": config.fast,
        },
    }
    with SimulatedRobot(config.elf, config=_sim_config(robot_file, config)) as robot:
        recorder = Recorder(
            path,
            info,
            overwrite=True,
            metadata=recording_metadata(robot_file, config.motor_model, seed=config.seed),
            geometry=RobotGeometry.from_robot(robot_file),
        )
        session = Session(
            robot.port,
            options=SessionOptions(robot_models=robot_models(robot_file, design.model.dynamics)),
        )
        try:
            session.add_listener(recorder)
            session.add_listener(watch)
            session.start()
            robot.on_truth(lambda t: session.feed_truth(time.time_ns(), t), 100.0)
            if not watch.wait(lambda: watch.mode == Mode.READY, config.ready_timeout_s):
                raise SimError(
                    f"the simulated robot did not become ready within {config.ready_timeout_s:g} s"
                )
            base = session.params_state().applied or Params.defaults()
            params = params_for_robot(robot_file, design, drive=config.motor_model, base=base)
            applied = session.set_params(params)
            if applied.outcome != "applied":
                outcome = f"params {applied.outcome}: {applied.reason}"
            else:
                armed = session.arm()
                if not armed.ok:
                    outcome = f"arm {armed.outcome}: {armed.reason}"
            if outcome == "ok":
                push_us, outcome = _drive(
                    robot, session, watch, config=config, index=index, total=total,
                    candidate=candidate, progress=progress,
                )  # fmt: skip
            if watch.mode == Mode.ARMED:
                session.disarm()
        finally:
            session.close()
            recorder.close()
    row = _measure(path, candidate, k1=k1, k2=k2, push_us=push_us, outcome=outcome)
    if progress is not None:
        progress(SweepProgress(index, total, candidate, config.duration_s, config.duration_s, row))
    return row


def _drive(
    robot: SimulatedRobot,
    session: Session,
    watch: _Watch,
    *,
    config: SweepConfig,
    index: int,
    total: int,
    candidate: Candidate,
    progress: ProgressFn | None,
) -> tuple[int | None, str]:
    """From ARM to the end of the run: the push, progress, faults. Returns (push time, outcome)."""
    if not watch.wait(lambda: watch.release_us is not None, 10.0):
        return None, "no armed frame after ARM"
    assert watch.release_us is not None
    release_us = watch.release_us
    push_us: int | None = None
    end_us = release_us + round(config.duration_s * 1e6)
    push_due = None if config.push_at_s is None else release_us + round(config.push_at_s * 1e6)
    last_report = 0.0
    stall_deadline = time.monotonic() + 30.0
    last_t = release_us
    while True:
        with watch.lock:
            t_us, mode, fault = watch.t_us or release_us, watch.mode, watch.fault
        if t_us != last_t:
            last_t = t_us
            stall_deadline = time.monotonic() + 30.0
        elif time.monotonic() > stall_deadline:
            return push_us, "no telemetry for 30 s"
        run_s = (t_us - release_us) * 1e-6
        if mode == Mode.FAULT:
            name = Fault(fault).name.lower() if fault in Fault._value2member_map_ else str(fault)
            return push_us, f"fault {name} at {run_s:.2f} s"
        if mode != Mode.ARMED:
            return push_us, f"mode {MODE_NAMES.get(int(mode or -1), mode)} at {run_s:.2f} s"
        if t_us >= end_us:
            return push_us, "ok"
        if push_due is not None and push_us is None and t_us >= push_due:
            reply = robot.request(f"push {config.push_rad_s!r}")
            push_us = round(float(reply.get("t", t_us * 1e-6)) * 1e6)
            session.emit(
                "info", "sim", "push",
                f"push {config.push_rad_s:g} rad/s at robot t={push_us * 1e-6:.4f} s",
            )  # fmt: skip
        if progress is not None and run_s - last_report >= 0.25:
            last_report = run_s
            progress(SweepProgress(index, total, candidate, run_s, config.duration_s))
        watch.wait(lambda t=t_us: watch.t_us != t, 0.05)  # type: ignore[misc]


def first_settle_s(t_s: np.ndarray, angle_deg: np.ndarray) -> float | None:
    """Start of the first stretch with ``|angle| < SETTLE_BAND_DEG`` lasting ``SETTLE_HOLD_S``.

    The overview's settling time asks for the band *for good* (the last stretch
    of the window); a robot that settles and later drifts away (the paper's
    2-state law does not hold the position) still settled here.
    """
    inside = np.abs(angle_deg) < SETTLE_BAND_DEG
    if t_s.size == 0:
        return None
    # Stretch starts and ends (exclusive) of consecutive in-band frames.
    edges = np.diff(np.concatenate(([0], inside.astype(np.int8), [0])))
    starts = np.flatnonzero(edges == 1)
    ends = np.flatnonzero(edges == -1)
    for a, b in zip(starts, ends, strict=True):
        if t_s[b - 1] - t_s[a] >= SETTLE_HOLD_S:
            return float(t_s[a] - t_s[0])
    return None


def _metrics(
    w: Window, push_s: float | None
) -> tuple[float | None, float | None, float | None, float | None]:
    """(J at the end, settling, push recovery, max tilt) with the overview's definitions."""
    builder = OverviewBuilder()
    pushed = push_s is None
    angle = w.col("kf_angle_deg")
    u = w.col("u")
    j = w.col("J")
    for i in range(w.size):
        t = float(w.t_mcu_s[i])
        if not pushed and push_s is not None and t >= push_s:
            builder.push(round(push_s * _NS))
            pushed = True
        builder.telemetry(
            round(t * _NS), float(angle[i]), float(u[i]), float(j[i]),
            MODE_NAMES.get(int(w.mode[i]), "unknown"),
        )  # fmt: skip
    summary = builder.build().summary
    # The builder was fed from the release on: its first release is this run's.
    settling = summary.releases[0].settling_time_s if summary.releases else None
    recovery = None
    if summary.pushes and summary.pushes[0].recovered:
        recovery = summary.pushes[0].recovery_time_s
    return summary.J_end, settling, recovery, summary.max_tilt_deg


def _measure(
    path: Path,
    candidate: Candidate,
    *,
    k1: float,
    k2: float,
    push_us: int | None,
    outcome: str,
) -> SweepRow:
    with open_review(path, cache_buckets=4) as review:
        w = review.window(0.0, review.duration_s + 1.0)
    armed = np.flatnonzero(w.mode == Mode.ARMED)
    if armed.size == 0:
        return SweepRow(candidate, k1, k2, None, None, None, None, None, None, outcome, path)
    t_mcu = w.t_mcu_s
    release_s = float(t_mcu[armed[0]])
    push_s = None if push_us is None else push_us * 1e-6
    # The builder's times are relative to its first frame: feed from the release on, and
    # only the armed stretch: a fault (reported in ``outcome``) ends the run like its end.
    run = np.flatnonzero(t_mcu >= release_s)
    stopped = np.flatnonzero(w.mode[run] != Mode.ARMED)
    if stopped.size:
        run = run[: stopped[0]]
    sub = Window(
        w.start_s, w.end_s, w.t_s[run], t_mcu[run],
        {c: v[run] for c, v in w.columns.items()}, w.mode[run],
    )  # fmt: skip
    j_end, settling, recovery, max_tilt = _metrics(sub, push_s)
    rel = t_mcu[run] - release_s
    return SweepRow(
        candidate=candidate,
        k1=k1,
        k2=k2,
        J=j_end,
        settling_time_s=settling,
        push_recovery_s=recovery,
        max_tilt_deg=max_tilt,
        push_t_s=None if push_s is None else push_s - release_s,
        first_settle_s=first_settle_s(rel, w.col("kf_angle_deg")[run]),
        outcome=outcome,
        file=path,
        t_s=rel,
        angle_deg=w.col("kf_angle_deg")[run],
        j_curve=w.col("J")[run],
    )


def run_sweep(
    candidates: Sequence[Candidate],
    config: SweepConfig,
    *,
    progress: ProgressFn | None = None,
) -> list[SweepRow]:
    """Run every candidate in turn (one simulator at a time: the machine has 2 cores).

    Raises
    ------
    DesignError
        The configuration is refused, or there is no candidate.
    GroundstationError
        The simulator, link or recording failed (the rows so far are lost: the
        recordings stay in ``out_dir``).

    """
    config.check()
    if not candidates:
        raise DesignError("no candidate to run")
    rows: list[SweepRow] = []
    for i, candidate in enumerate(candidates, 1):
        try:
            rows.append(
                run_candidate(candidate, config, index=i, total=len(candidates), progress=progress)
            )
        except GroundstationError as exc:
            raise type(exc)(f"candidate {candidate.name}: {exc}") from exc
    return rows


# -- output --------------------------------------------------------------------------------


def _fmt(value: float | None, digits: int) -> str:
    return "n/a" if value is None or not math.isfinite(value) else f"{value:.{digits}f}"


def markdown_table(rows: Sequence[SweepRow]) -> str:
    """The paper's table (Q11, Q22, R, K1, K2, J, settling, push recovery) plus context."""
    paper = any(r.candidate in PAPER_J for r in rows)
    head = ["Q11", "Q22", "R", "K1", "K2", "J", "settling (s)", "push recovery (s)"]
    head += ["first in band (s)", "max tilt (deg)", "push at (s)", "outcome"]
    head += ["paper J"] if paper else []
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        c = r.candidate
        cells = [
            f"{c.q11:g}", f"{c.q22:g}", f"{c.r:g}", _fmt(r.k1, 4), _fmt(r.k2, 4), _fmt(r.J, 2),
            _fmt(r.settling_time_s, 3), _fmt(r.push_recovery_s, 3), _fmt(r.first_settle_s, 3),
            _fmt(r.max_tilt_deg, 2), _fmt(r.push_t_s, 3), r.outcome,
        ]  # fmt: skip
        if paper:
            cells.append(_fmt(PAPER_J.get(c), 2))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


CSV_COLUMNS: Final = (
    "q11", "q22", "r", "k1", "k2", "J", "settling_time_s", "push_recovery_s",
    "first_settle_s", "max_tilt_deg", "push_t_s", "outcome", "file",
)  # fmt: skip


def csv_text(rows: Sequence[SweepRow]) -> str:
    """The table as CSV (empty cells where a value is not available)."""
    out = io.StringIO()
    writer = csv.writer(out, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)

    def cell(v: float | None) -> str:
        return "" if v is None or not math.isfinite(v) else repr(float(v))

    for r in rows:
        c = r.candidate
        writer.writerow([
            cell(c.q11), cell(c.q22), cell(c.r), cell(r.k1), cell(r.k2), cell(r.J),
            cell(r.settling_time_s), cell(r.push_recovery_s), cell(r.first_settle_s),
            cell(r.max_tilt_deg), cell(r.push_t_s), r.outcome,
            "" if r.file is None else str(r.file),
        ])  # fmt: skip
    return out.getvalue()


PALETTE: Final = (
    "#0072b2", "#d55e00", "#009e73", "#cc79a7", "#e69f00", "#56b4e9", "#f0e442", "#000000",
)  # fmt: skip


def _decimate(t: np.ndarray, y: np.ndarray, n: int = 600) -> tuple[np.ndarray, np.ndarray]:
    if t.size <= n:
        return t, y
    idx = np.linspace(0, t.size - 1, n).astype(int)
    return t[idx], y[idx]


def svg_plot(rows: Sequence[SweepRow], *, width: int = 900, panel_h: int = 260) -> str:
    """Tilt and J after the release, one line per candidate, as a standalone SVG."""
    runs = [r for r in rows if r.t_s.size > 1]
    left, right, top = 70, width - 20, 30
    panels = (("tilt (Kalman, deg)", "angle_deg"), ("J", "j_curve"))
    height = top + len(panels) * (panel_h + 40) + 20 + 18 * len(runs)
    parts = [
        f'<svg xmlns="http://www.w3.org/2000/svg" width="{width}" height="{height}" '
        f'font-family="sans-serif" font-size="12">',
        f'<rect width="{width}" height="{height}" fill="white"/>',
        f'<text x="{left}" y="18" font-size="14">LQR sweep on the simulated robot '
        f"(time after the release, robot clock)</text>",
    ]
    t_max = max((float(r.t_s[-1]) for r in runs), default=1.0) or 1.0
    for p, (title, attr) in enumerate(panels):
        y0 = top + p * (panel_h + 40) + 10
        y1 = y0 + panel_h
        values = [getattr(r, attr)[np.isfinite(getattr(r, attr))] for r in runs]
        flat = np.concatenate(values) if values else np.zeros(1)
        lo, hi = (float(flat.min()), float(flat.max())) if flat.size else (0.0, 1.0)
        if hi - lo < 1e-9:
            lo, hi = lo - 1.0, hi + 1.0
        parts.append(
            f'<rect x="{left}" y="{y0}" width="{right - left}" height="{panel_h}" '
            f'fill="none" stroke="#444"/>'
        )
        parts.append(f'<text x="{left}" y="{y0 - 4}">{title}</text>')
        parts.append(f'<text x="4" y="{y0 + 12}">{hi:.4g}</text>')
        parts.append(f'<text x="4" y="{y1}">{lo:.4g}</text>')
        parts.append(f'<text x="{left}" y="{y1 + 16}">0 s</text>')
        parts.append(f'<text x="{right - 50}" y="{y1 + 16}">{t_max:.1f} s</text>')
        if lo < 0 < hi:
            zy = y1 - (0 - lo) / (hi - lo) * panel_h
            parts.append(
                f'<line x1="{left}" x2="{right}" y1="{zy:.1f}" y2="{zy:.1f}" stroke="#ccc"/>'
            )
        for k, r in enumerate(runs):
            t, y = _decimate(r.t_s, getattr(r, attr))
            ok = np.isfinite(y)
            xs = left + t[ok] / t_max * (right - left)
            ys = y1 - (y[ok] - lo) / (hi - lo) * panel_h
            pts = " ".join(f"{a:.1f},{b:.1f}" for a, b in zip(xs, ys, strict=True))
            color = PALETTE[k % len(PALETTE)]
            parts.append(
                f'<polyline fill="none" stroke="{color}" stroke-width="1.2" points="{pts}"/>'
            )
    ly = top + len(panels) * (panel_h + 40) + 10
    for k, r in enumerate(runs):
        c = r.candidate
        color = PALETTE[k % len(PALETTE)]
        parts.append(
            f'<rect x="{left}" y="{ly + 18 * k}" width="14" height="4" fill="{color}"/>'
            f'<text x="{left + 20}" y="{ly + 18 * k + 6}">Q11={c.q11:g} Q22={c.q22:g} '
            f"R={c.r:g}: K=({r.k1:.4f}, {r.k2:.4f}), J={_fmt(r.J, 2)}, {r.outcome}</text>"
        )
    parts.append("</svg>")
    return "\n".join(parts) + "\n"
