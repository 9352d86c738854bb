"""One robot simulated, another's gains applied: does the identified design hold the real one."""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

from groundstation.design.robot_design import design_for_robot, robot_models
from groundstation.listener import SimTruth
from groundstation.robot import Robot
from groundstation.robot.firmware_params import params_for_robot
from groundstation.session import Session, SessionOptions
from groundstation.sim import SimConfig, SimulatedRobot
from protocol.messages import Telemetry
from protocol.spec import Fault, Mode
from tests.keeper import KeepingListener

RECOVERED_DEG = 1.0


@dataclass(frozen=True)
class PushResult:
    """How the simulated robot took a push under the gains designed for another file."""

    final_mode: str
    final_fault: str
    recovery_s: float | None
    max_tilt_after_deg: float
    gains: tuple[float, ...]


def push_under_designed_gains(
    simulated: Robot, designed_for: Robot, *, push_rad_s: float, push_at_s: float, end_s: float
) -> PushResult:
    """Simulate ``simulated`` with the gains ``designed_for``'s file designs; push it once."""
    design = design_for_robot(designed_for)
    params = params_for_robot(designed_for, design, drive="dc")
    config = SimConfig.from_robot(simulated, seed=5, tilt_deg=3.0, speed=0.0)
    truth: list[SimTruth] = []
    lock = threading.Lock()
    keeper = KeepingListener()

    def keep(t: SimTruth) -> None:
        with lock:
            truth.append(t)

    with SimulatedRobot(config=config) as sim:
        session = Session(sim.port, options=SessionOptions(robot_models=robot_models(simulated)))
        session.add_listener(keeper)
        try:
            session.start()
            sim.on_truth(keep, 200.0)
            deadline = time.monotonic() + 60.0
            while not any(
                isinstance(r.message, Telemetry) and r.message.mode == Mode.READY
                for _, r in keeper.frames[-50:]
            ):
                assert time.monotonic() < deadline, "the simulated robot never became ready"
                time.sleep(0.05)
            assert session.set_params(params, timeout_s=5.0).ok
            assert session.arm().ok
            released = float(sim.wait_event("released", timeout_s=30.0)["t"])
            pushed_at = None
            while True:
                with lock:
                    now = truth[-1].t_sim_s if truth else 0.0
                if pushed_at is None and now >= released + push_at_s:
                    pushed_at = float(sim.request(f"push {push_rad_s!r}")["t"])
                if now >= released + end_s:
                    break
                time.sleep(0.005)
        finally:
            session.close()
    latest = next(r.message for _, r in reversed(keeper.frames) if isinstance(r.message, Telemetry))
    assert pushed_at is not None
    after = [s for s in truth if s.t_sim_s >= pushed_at]
    out = [s.t_sim_s for s in after if abs(s.phi_deg) >= RECOVERED_DEG]
    recovery: float | None = 0.0 if not out else out[-1] - pushed_at
    if out and out[-1] >= after[-1].t_sim_s - 0.05:
        recovery = None  # still leaning when the run ends
    return PushResult(
        final_mode=Mode(latest.mode).name.lower(),
        final_fault=Fault(latest.fault).name.lower(),
        recovery_s=recovery,
        max_tilt_after_deg=max(abs(s.phi_deg) for s in after),
        gains=tuple(design.K),
    )
