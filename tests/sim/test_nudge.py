"""The setpoint nudge on the real firmware ELF in the simulated DC-motor robot.

Booted and armed as the position-hold test (the stiff 4-state design,
``POSITION_HOLD_STIFF_WEIGHTS``, R = 3, on the robot file's wheeled model,
released at 5 deg), then one NUDGE of +0.10 m (the most one command may move):
the robot drives to the new setpoint and stands there, ARMED and balancing.
Switched to the paper's 2-state mode while ARMED, it refuses the next nudge
(REFUSED_MODE), and a NaN or too-long nudge is INVALID_ARG on the chip itself
(the station would never send them). Measured (seed 3): within 2 cm for good
7.4 s after the nudge (it overshoots to 14.8 cm), 0.15 cm off after 10 s,
|phi| up to 6.6 deg: the preset is stiff enough for the motors' friction
(see its docstring), and a 10 cm step then asks for 5.8 N at once.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from dataclasses import dataclass

import numpy as np
import pytest

from groundstation.design.lqr import POSITION_HOLD_STIFF_WEIGHTS
from groundstation.sim import SimConfig
from protocol import messages as msg
from protocol.spec import NUDGE_MAX_M, Command, CommandStatus, Mode

from .station import Station
from .test_firmware import _start, _stop
from .test_position_hold import params_for

pytestmark = [pytest.mark.sim, pytest.mark.slow]

SETTLE_S = 8.0  # after the release, before the nudge
ARRIVE_S = 10.0  # the nudge's deadline
TOLERANCE_M = 0.02
PHI_LIMIT_DEG = 3.0


def nudge(station: Station, arg_m: float) -> msg.CommandAck:
    """Send NUDGE with ``arg_m`` and wait for its COMMAND_ACK (``Station.command`` sends 0)."""
    rid = 1000 + len(station.messages(msg.CommandAck))
    station.send(msg.CommandMsg(request_id=rid, command=int(Command.NUDGE), arg=arg_m))
    ack: msg.CommandAck = station.wait_for(
        lambda: next((a for a in station.messages(msg.CommandAck) if a.request_id == rid), None),
        10.0,
    )
    assert ack.command == Command.NUDGE
    return ack


@dataclass(frozen=True)
class Nudged:
    t_s: np.ndarray
    x_m: np.ndarray
    phi_deg: np.ndarray
    nudged_t_s: float
    x_before_m: float
    fallen: bool


@pytest.fixture(scope="module")
def nudged() -> Iterator[Nudged]:
    hold = params_for(POSITION_HOLD_STIFF_WEIGHTS)
    r = _start(SimConfig(seed=3, tilt_deg=5.0), params=hold)
    try:
        r.station.wait_t(r.released_t_s + SETTLE_S)
        before = [s for s in r.station.truth if s.t_sim_s >= r.station.truth[-1].t_sim_s - 0.5]
        x_before_m = float(np.mean([s.x_m for s in before]))
        assert max(abs(math.degrees(s.phi_rad)) for s in before) < 1.0  # settled
        assert max(abs(s.x_dot_mps) for s in before) < 0.05
        # Bad arguments on the chip: refused, nothing moves (the station never sends them).
        for bad in (math.nan, math.inf, 2 * NUDGE_MAX_M, -1.0):
            assert nudge(r.station, bad).status == CommandStatus.INVALID_ARG
        ack = nudge(r.station, NUDGE_MAX_M)
        assert (ack.status, ack.mode) == (CommandStatus.OK, Mode.ARMED)
        nudged_t_s = r.station.truth[-1].t_sim_s
        r.station.wait_t(nudged_t_s + ARRIVE_S + 0.5, timeout_s=120.0)
        truth = [s for s in r.station.truth if nudged_t_s - 0.1 <= s.t_sim_s <= nudged_t_s + 10.0]
        tel = [t for t in r.station.telemetry() if t.t_us * 1e-6 >= nudged_t_s]
        assert {t.mode for t in tel} == {Mode.ARMED}

        # Back to the paper's law while ARMED (bumpless): no position to move any more.
        paper = params_for((1650.0, 25.0))
        assert r.station.set_params(paper).status == 0
        refused = nudge(r.station, 0.05)
        assert (refused.status, refused.mode) == (CommandStatus.REFUSED_MODE, Mode.ARMED)
    finally:
        _stop(r)
    yield Nudged(
        np.array([s.t_sim_s for s in truth]),
        np.array([s.x_m for s in truth]),
        np.degrees([s.phi_rad for s in truth]),
        nudged_t_s,
        x_before_m,
        any(s.fallen for s in truth),
    )


def test_a_nudge_moves_the_robot_10_cm_and_the_paper_mode_refuses(nudged: Nudged) -> None:
    t_s, x_m, x_before_m, nudged_t_s = nudged.t_s, nudged.x_m, nudged.x_before_m, nudged.nudged_t_s
    target_m = x_before_m + NUDGE_MAX_M
    assert t_s[-1] - nudged_t_s >= ARRIVE_S - 0.05
    assert not nudged.fallen
    # It went there (forward, + x), and within the 10 s it is and stays within 2 cm of it.
    assert x_m.max() > x_before_m + 0.08
    away_m = np.abs(x_m - target_m)
    outside = np.nonzero(away_m >= TOLERANCE_M)[0]
    assert away_m[-1] < TOLERANCE_M, f"{away_m[-1] * 100:.1f} cm off after 10 s"
    arrived_s = float(t_s[outside[-1] + 1] - nudged_t_s) if outside.size else 0.0
    assert arrived_s < ARRIVE_S - 1.0, f"within 2 cm for good only {arrived_s:.2f} s after"


@pytest.mark.xfail(
    strict=True,
    reason=(
        "not met on the DC-motor robot: |phi| up to 6.6 deg (seed 3); the stiff preset "
        "(k_x = -57.7 N/m, stiff enough for the motors' friction) asks for 5.8 N at once "
        "for a 10 cm step (the (1000, 100) design leaned 2.15 deg on the ideal force source)"
    ),
)
def test_a_nudge_leans_less_than_3_deg(nudged: Nudged) -> None:
    lean_deg = np.abs(nudged.phi_deg).max()
    assert lean_deg < PHI_LIMIT_DEG, f"leaned {lean_deg:.2f} deg"
