"""The identification run: the simulated robot balancing under a known, bounded excitation.

``run_identification`` starts the simulated robot of a robot file, gives it the
gains its file's weights design with gentle position hold, arms it and, while it
balances, excites it twice over: the firmware adds a bounded PRBS to u (``excite_amp_n``,
stepping every ``excite_bit_ms``; the u in TELEMETRY includes it), and the scenario
socket pushes it (instant changes of phi_dot: random signs, amplitudes in
``[push_min, push_max]`` rad/s, intervals in ``[interval_min, interval_max]`` s, from
``seed``). The fit then sees phi, phi_dot and u vary independently of each other, which
a quiet closed loop (u a fixed function of the state) does not give. The excitation
runs only while ARMED, and the firmware's tilt cut-off and runaway guard stop it. The run
records the session (with ``/sim/truth``), and its ``sim`` metadata record
says how it was excited; it stops at once on any FAULT and says so.
"""

from __future__ import annotations

import logging
import random
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import msgspec

from groundstation.errors import SimError
from protocol.messages import Telemetry
from protocol.spec import Fault, Mode

if TYPE_CHECKING:
    from groundstation.link.stats import LinkStats
    from groundstation.listener import SimTruth, StationEvent
    from groundstation.robot import Robot
    from groundstation.session import Session
    from groundstation.sim._robot import SimulatedRobot
    from protocol.codec import Received

__all__ = ["Excitation", "IdentificationRun", "run_identification"]

_log = logging.getLogger(__name__)

MAX_DURATION_S = 60.0
"""The longest run: the excitation is for a fit, not a soak."""


@dataclass(frozen=True, slots=True)
class Excitation:
    """The excitation of an identification run: the firmware's PRBS on u, and pushes.

    ``prbs_amp_n`` (N, at most the firmware's bound, 3 N) is added to u in steps of
    ``prbs_bit_ms`` (the firmware's ``excite_amp_n``, ``excite_bit_ms``; 0 N: none);
    pushes (rad/s of phi_dot, s between them) move the whole state. The defaults keep the
    tilt within a few degrees on robots like the paper's (a 1 rad/s push peaks near
    2.7 deg there), far inside any tilt cut-off.
    """

    prbs_amp_n: float = 1.0
    prbs_bit_ms: int = 20
    push_min_rad_s: float = 0.4
    push_max_rad_s: float = 1.0
    interval_min_s: float = 0.6
    interval_max_s: float = 1.2
    settle_s: float = 1.0

    def schedule(self, duration_s: float, seed: int) -> list[tuple[float, float]]:
        """``(time after arming in s, rate in rad/s)`` of every push of a run."""
        rng = random.Random(seed)
        out: list[tuple[float, float]] = []
        t = self.settle_s
        while True:
            t += rng.uniform(self.interval_min_s, self.interval_max_s)
            if t >= duration_s - self.interval_min_s:
                return out
            rate = rng.uniform(self.push_min_rad_s, self.push_max_rad_s)
            out.append((t, rate if rng.random() < 0.5 else -rate))

    def metadata(self) -> dict[str, str]:
        """How the recording was excited, for its ``sim`` metadata record."""
        kind = "prbs+pushes" if self.prbs_amp_n > 0.0 else "pushes"
        return {
            "identify_excitation": kind,
            "prbs_amp_n": repr(self.prbs_amp_n),
            "prbs_bit_ms": str(self.prbs_bit_ms),
            "push_min_rad_s": repr(self.push_min_rad_s),
            "push_max_rad_s": repr(self.push_max_rad_s),
            "interval_min_s": repr(self.interval_min_s),
            "interval_max_s": repr(self.interval_max_s),
        }


@dataclass(frozen=True, slots=True)
class IdentificationRun:
    """What an identification run did: pushes applied, how it ended, where it was recorded."""

    pushes: int
    duration_s: float
    final_mode: str
    final_fault: str
    recording: Path

    def lines(self) -> list[str]:
        """The run as short human-readable lines."""
        return [
            f"identification run: {self.pushes} pushes in {self.duration_s:.1f} s, "
            f"final mode {self.final_mode}, fault {self.final_fault}",
            f"recorded to {self.recording}",
            f"fit it: groundstation identify {self.recording}",
        ]


class _Watch:
    """A SessionListener that keeps the latest frame."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.latest: Telemetry | None = None
        self.ready = threading.Event()

    def on_received(self, t_ns: int, received: Received) -> None:
        message = received.message
        if isinstance(message, Telemetry):
            with self.lock:
                self.latest = message
            if message.mode == Mode.READY:
                self.ready.set()

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        del t_ns, event

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        del t_ns, stats

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        del t_ns, truth


def _excite(  # noqa: PLR0917 (the run's parts, passed once)
    sim: SimulatedRobot,
    session: Session,
    watch: _Watch,
    plan: list[tuple[float, float]],
    released_s: float,
    duration_s: float,
    progress: Callable[[str], None] | None,
) -> tuple[int, str, float]:
    """Push as planned until ``duration_s`` after the release or a FAULT.

    Returns the pushes applied, the fault's name ("" for none) and the last time seen.
    """
    done = 0
    stall = time.monotonic() + 30.0
    last_t = -1.0
    while True:
        with watch.lock:
            latest = watch.latest
        if latest is None:
            raise SimError("no telemetry from the simulated robot")
        t = latest.t_us * 1e-6 - released_s
        if latest.mode == Mode.FAULT:
            return done, Fault(latest.fault).name.lower(), t
        if t != last_t:
            last_t, stall = t, time.monotonic() + 30.0
        elif time.monotonic() > stall:
            raise SimError("no telemetry from the simulated robot for 30 s")
        if t >= duration_s:
            return done, "", t
        while plan and t >= plan[0][0]:
            _, rate = plan.pop(0)
            sim.request(f"push {rate!r}")
            session.emit("info", "identify", "push", f"push {rate:g} rad/s")
            done += 1
            if progress is not None:
                progress(f"t={t:5.2f} s  push {rate:+.2f} rad/s")
        time.sleep(0.002)


def run_identification(
    robot: Robot,
    duration_s: float,
    record_path: Path,
    seed: int = 1,
    *,
    excitation: Excitation | None = None,
    elf: Path | None = None,
    fast: bool = True,
    tilt_deg: float = 3.0,
    truth_hz: float = 100.0,
    progress: Callable[[str], None] | None = None,
) -> IdentificationRun:
    """Run the simulated ``robot`` balancing under pushes for ``duration_s`` and record it.

    Parameters
    ----------
    robot
        The robot file to simulate (its gains are designed from its weights).
    duration_s
        Robot seconds after the release (0 < duration <= 60).
    record_path
        The ``.mcap`` to write.
    seed
        The simulator's noise seed and the push sequence's.
    excitation
        The pushes (default :class:`Excitation`).
    elf
        Firmware ELF (default ``firmware/build/robot.elf``).
    fast
        Free running (default) instead of real time.
    tilt_deg
        Initial tilt, held until armed.
    truth_hz
        Rate of ``/sim/truth`` in the recording.
    progress
        Called with a line for each push.

    Raises
    ------
    SimError
        A bad duration, the simulator or robot did not come up, the gains or ARM were
        refused, or the robot faulted during the run (the recording is kept and says so).

    """
    from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr
    from groundstation.design.model import wheeled_model
    from groundstation.design.robot_design import robot_models
    from groundstation.record import Recorder
    from groundstation.robot.firmware_params import params_for_robot
    from groundstation.session import Session, SessionOptions
    from groundstation.sim._robot import SimConfig, SimulatedRobot
    from groundstation.sim.headless import recording_metadata

    if not (0.0 < duration_s <= MAX_DURATION_S):
        raise SimError(f"--duration must be in (0, {MAX_DURATION_S:g}] s, got {duration_s:g}")
    shape = excitation if excitation is not None else Excitation()
    # Position hold, gently: the 2-state law lets the wheels' speed creep up under repeated
    # pushes until the back-EMF leaves the motors no headroom (the paper's robot fell at
    # 12 s), and a stiff hold keeps the wheels so still that they stick (no fit there).
    c = robot.control
    x_weights = POSITION_HOLD_WEIGHTS
    design = design_lqr(
        (x_weights[0], x_weights[1], c.q11, c.q22), c.r, model=wheeled_model(robot, 4)
    )
    params = msgspec.structs.replace(
        params_for_robot(robot, design, drive="dc"),
        excite_amp_n=shape.prbs_amp_n,
        excite_bit_ms=shape.prbs_bit_ms,
        excite_seed=1 + (seed - 1) % 65535,
    )
    config = SimConfig.from_robot(robot, seed=seed, tilt_deg=tilt_deg, speed=0.0 if fast else 1.0)
    plan = shape.schedule(duration_s, seed)
    watch = _Watch()
    metadata = recording_metadata(robot, "dc", seed=seed, tilt_deg=tilt_deg, **shape.metadata())
    done, fault, last_t = 0, "", 0.0
    with SimulatedRobot(elf, config=config) as sim:
        session = Session(sim.port, options=SessionOptions(robot_models=robot_models(robot)))
        recorder = Recorder(record_path, {"sim": {"seed": seed}}, metadata=metadata)
        session.add_listener(recorder)
        session.add_listener(watch)
        try:
            session.start()
            sim.on_truth(lambda t: session.feed_truth(time.time_ns(), t), truth_hz)
            if not watch.ready.wait(60.0):
                raise SimError("the simulated robot did not become ready within 60 s")
            applied = session.set_params(params, timeout_s=5.0)
            if not applied.ok:
                raise SimError(f"the robot file's parameters were refused: {applied.reason}")
            armed = session.arm()
            if not armed.ok:
                raise SimError(f"ARM refused: {armed.reason}")
            released = float(sim.wait_event("released", timeout_s=30.0)["t"])
            done, fault, last_t = _excite(sim, session, watch, plan, released, duration_s, progress)
            if fault:
                session.disarm()
        finally:
            session.close()
            recorder.close()
    if fault:
        raise SimError(
            f"the identification run stopped: FAULT {fault.upper()} at t={last_t:.2f} s "
            f"after {done} pushes (recorded to {record_path}; do not fit it)"
        )
    return IdentificationRun(
        pushes=done,
        duration_s=max(last_t, 0.0),
        final_mode="armed",
        final_fault="none",
        recording=record_path,
    )
