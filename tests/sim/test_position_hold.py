"""Position hold on the real firmware ELF in the simulated DC-motor robot.

The stiff 4-state design (``POSITION_HOLD_STIFF_WEIGHTS``, R = 3) against the
paper's 2-state one, both designed on the default robot file's wheeled model,
same seed, same 5 deg release, same 1.0 rad/s push: the robot stays within
5 cm of where it was released for the 60 s after the push (measured 2.9 cm,
seed 3); the paper's robot, for contrast, wanders off. What is not met
(xfail, measured numbers in the reasons) comes from the motors' Coulomb
friction (2.8 N at u, both wheels): the firmware's drive compensates a stuck
wheel's friction only in part below that, so a wheel at rest turns only from
|u| = 1.4 N on. The stiff loop commands that 2.4 cm from its setpoint and
then sticks and slips there for good, leaning up to 1.6 deg each time it
breaks free; the gentle default (k_x = -0.18 N/m) would need 7.7 m.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_STIFF_WEIGHTS, POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.design.robot_design import robot_model
from groundstation.robot import load_robot
from groundstation.robot.firmware_params import params_for_robot
from groundstation.sim import SimConfig
from protocol import messages as msg
from protocol.spec import Mode

from .test_firmware import _start, _stop

pytestmark = [pytest.mark.sim, pytest.mark.slow]

R = 3.0
PUSH_AFTER_S = 5.0  # after the release
RETURN_BY_S = 10.0  # after the push
HOLD_S = 60.0


@dataclass(frozen=True)
class Trace:
    t_s: np.ndarray
    phi_deg: np.ndarray
    x_m: np.ndarray
    released_t_s: float
    push_t_s: float
    applied: msg.Params


def params_for(weights: tuple[float, ...]) -> msg.Params:
    """The default robot file's parameters with ``weights`` designed on its wheeled model."""
    robot = load_robot()
    design = design_lqr(weights, R, model=robot_model(robot, len(weights), "wheeled"))
    return params_for_robot(robot, design, drive="dc")


def run(params: msg.Params, until_after_push_s: float) -> Trace:
    r = _start(SimConfig(seed=3, tilt_deg=5.0), params=params)
    try:
        r.station.wait_t(r.released_t_s + PUSH_AFTER_S)
        push_t = r.station.truth[-1].t_sim_s
        r.robot.push(1.0)
        r.station.wait_t(push_t + until_after_push_s, timeout_s=240.0)
        assert r.station.telemetry()[-1].mode == Mode.ARMED
        tr = list(r.station.truth)
        return Trace(
            np.array([s.t_sim_s for s in tr]),
            np.array([math.degrees(s.phi_rad) for s in tr]),
            np.array([s.x_m for s in tr]),
            r.released_t_s,
            push_t,
            r.station.messages(msg.ParamAck)[-1].params,
        )
    finally:
        _stop(r)


def recovered_after_s(trace: Trace, tol_deg: float = 1.0) -> float:
    """Time from the push until |phi| stays below ``tol_deg``."""
    after = trace.t_s > trace.push_t_s
    t, phi = trace.t_s[after], trace.phi_deg[after]
    outside = np.nonzero(np.abs(phi) >= tol_deg)[0]
    return float(t[outside[-1]] - trace.push_t_s) if outside.size else 0.0


def x_at(trace: Trace, t_s: float) -> float:
    return float(np.interp(t_s, trace.t_s, trace.x_m))


@pytest.fixture(scope="module")
def paper() -> Iterator[Trace]:
    yield run(params_for((1650.0, 25.0)), until_after_push_s=5.0)


@pytest.fixture(scope="module")
def hold() -> Iterator[Trace]:
    yield run(params_for(POSITION_HOLD_STIFF_WEIGHTS), until_after_push_s=RETURN_BY_S + HOLD_S)


def test_the_robot_runs_the_four_state_law(hold: Trace) -> None:
    assert hold.applied.k_x != 0.0
    assert hold.applied.q_x == pytest.approx(POSITION_HOLD_STIFF_WEIGHTS[0])


def test_returns_to_within_5_cm_of_its_start_and_stays_for_60_s(hold: Trace) -> None:
    start_m = x_at(hold, hold.released_t_s)
    settled = hold.t_s >= hold.push_t_s + RETURN_BY_S
    assert settled.any()
    assert hold.t_s[-1] - hold.t_s[settled][0] >= HOLD_S - 0.5
    away_m = np.abs(hold.x_m[settled] - start_m)
    assert away_m.max() < 0.05, f"{away_m.max() * 100:.1f} cm from the start"
    # The push did move it: it leaned well past the hold's swings and rolled.
    pushed = (hold.t_s > hold.push_t_s) & (hold.t_s < hold.push_t_s + 1.0)
    assert np.abs(hold.phi_deg[pushed]).max() > 3.0
    assert np.ptp(hold.x_m[pushed]) > 0.02
    assert np.abs(hold.phi_deg[settled]).max() < 3.0  # and it balanced all along


@pytest.mark.xfail(
    strict=True,
    reason=(
        "not met on the DC-motor robot: the wheels stick at rest (the drive's friction "
        "compensation of a stuck wheel is partial below |u| = 2.8 N, so a wheel breaks free "
        "only from |u| = 1.4 N); the stiff hold sticks and slips between -2.2 and +2.9 cm "
        "for good, |phi| up to 1.6 deg each time it breaks free (seed 3)"
    ),
)
def test_holding_it_stays_within_1_deg(hold: Trace) -> None:
    settled = hold.t_s >= hold.push_t_s + RETURN_BY_S
    assert np.abs(hold.phi_deg[settled]).max() < 1.0


@pytest.mark.xfail(
    strict=True,
    reason=(
        "not met on the DC-motor robot: the stiff hold never stays below 1 deg after the "
        "push (last above it 68.8 s after the push, the end of the run, seed 3): it sticks "
        "and slips for good, up to 1.6 deg (see test_holding_it_stays_within_1_deg)"
    ),
)
def test_recovers_from_the_push_within_150_percent_of_the_paper(paper: Trace, hold: Trace) -> None:
    paper_s = recovered_after_s(paper)
    hold_s = recovered_after_s(hold)
    assert 0.0 < paper_s < 1.0
    assert hold_s <= 1.5 * paper_s, f"{hold_s:.3f} s vs the paper's {paper_s:.3f} s"


def test_the_papers_robot_wanders_off(paper: Trace) -> None:
    start_m = x_at(paper, paper.released_t_s)
    assert abs(paper.x_m[-1] - start_m) > 0.05


@pytest.mark.xfail(
    strict=True,
    reason=(
        "not met on the DC-motor robot: noise-free, the gentle default rolls backward at "
        "~0.05 m/s (1.5 rad/s at the wheel) and never comes back, 163.6 cm peak to peak "
        "from 25 s to 65 s; at that speed the drive's friction compensation falls short by "
        "0.3 N (mean u -0.28 N commanded, motor torque -2.83 N against the friction's "
        "2.82 N, 0.02 N delivered), which k_x = -0.18 N/m answers only 1.6 m away"
    ),
)
def test_a_gentle_position_loop_settles_instead_of_cycling() -> None:
    """With noise-free sensors the gentle default comes to rest: no limit cycle.

    Before the wheel acceleration came off the accelerometer's angle linearly
    (``firmware/core/accel_comp.h``), the count spikes inside the atan2 biased the tilt
    by +1.5 deg per m/s, which took most of the speed feedback away: this run cycled
    +-5 cm with a 24 s period (10.6 cm peak to peak from 25 s to 65 s); then 0.8 cm on the
    ideal force source.
    """
    quiet = SimConfig(
        seed=3, tilt_deg=5.0, accel_density_ug=0.0, gyro_density_mdps=0.0, bias_rw_dps=0.0
    )
    r = _start(quiet, params=params_for(POSITION_HOLD_WEIGHTS))
    try:
        r.station.wait_t(r.released_t_s + 65.0, timeout_s=240.0)
        assert r.station.telemetry()[-1].mode == Mode.ARMED
        tr = [s for s in r.station.truth if s.t_sim_s >= r.released_t_s + 25.0]
    finally:
        _stop(r)
    x_m = np.array([s.x_m for s in tr])
    assert tr[-1].t_sim_s - tr[0].t_sim_s > 39.0
    assert x_m.max() - x_m.min() < 0.02, f"{(x_m.max() - x_m.min()) * 100:.1f} cm peak to peak"
    assert abs(x_m.mean() - 0.0) < 0.03  # near where it was released (x = 0 at ARM)
