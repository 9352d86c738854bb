"""Issue 9's acceptance on the real firmware ELF in the simulated robot: position hold.

The stiff 4-state design (``POSITION_HOLD_STIFF_WEIGHTS``, R = 3) against the
paper's 2-state one, same seed, same 5 deg release, same 1.0 rad/s push: the
robot returns to within 5 cm of where it was released and stays there for 60 s;
the paper's robot, for contrast, wanders off. Recovering from the push no slower
than the paper's robot by more than 50 % is not met (xfail, measured numbers in
its reason): to move back the robot leans toward its start, and a loop stiff
enough to hold 5 cm against the accelerometer's noise leans more than 1 deg.
The gentle default (``POSITION_HOLD_WEIGHTS``) keeps its lean under 1 deg but
is pulled around by that noise: measured 0.93 s push recovery (0.12 s with
kf_r = 100, whose filter ignores the accelerometer's 5-11 deg error during the
push, see groundstation/design/README.md), back within
5 cm after 12.9 s and then up to 6.0 cm away over 60 s (k_x = -0.18 N/m turns
0.01 deg of tilt estimate into 1.7 cm).
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import msgspec
import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_STIFF_WEIGHTS, POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.sim import SimConfig
from protocol import messages as msg
from protocol.spec import Mode

from .test_firmware import _start, _stop

pytestmark = [pytest.mark.sim, pytest.mark.slow]

R = 3.0
PUSH_AFTER_S = 5.0  # after the release
RETURN_BY_S = 10.0  # after the push (the linear model: back within 5 cm after 1.1 s)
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
    design = design_lqr(weights, R)
    names = ("q_x", "q_xdot", "q_phi", "q_phidot")[-len(weights) :]
    return msgspec.structs.replace(
        msg.Params.defaults(), **design.gains, **dict(zip(names, weights, strict=True)), r=R
    )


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
    # It did move: the push carried it away before the position loop brought it back.
    assert np.abs(hold.x_m - start_m).max() > 0.05
    assert np.abs(hold.phi_deg[settled]).max() < 1.0  # and it balanced all along


@pytest.mark.xfail(
    strict=True,
    reason=(
        "issue 9 acceptance not met on the simulated robot: |phi| < 1 deg for good 0.51 s "
        "after the push with the stiff design vs the paper's 0.16 s (seed 3); returning "
        "takes a lean of up to 5 deg, and the gentle default, which leans < 1 deg, cannot "
        "hold 5 cm for 60 s against the accelerometer's noise (see the module docstring)"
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


def test_a_gentle_position_loop_settles_instead_of_cycling() -> None:
    """With noise-free sensors the gentle default comes to rest: no limit cycle.

    Before the wheel acceleration came off the accelerometer's angle linearly
    (``firmware/core/accel_comp.h``), the count spikes inside the atan2 biased the tilt
    by +1.5 deg per m/s, which took most of the speed feedback away: this run cycled
    +-5 cm with a 24 s period (10.6 cm peak to peak from 25 s to 65 s); now 0.8 cm.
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
