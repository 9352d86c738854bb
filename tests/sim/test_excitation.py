"""The identification excitation on the real firmware ELF in simavr.

With ``excite_amp_n`` > 0 the firmware adds +-excite_amp_n to u while ARMED, a PRBS
from a 16-bit Galois LFSR (taps 0xB400) started at ``excite_seed`` at ARM, one bit
per ``excite_bit_ms`` (firmware/README.md). TELEMETRY.u carries the law's u plus the
excitation, so the excitation is TELEMETRY.u less the law's u rebuilt from the same
frame; it must be the documented sequence, the robot must keep balancing, and it
must stop at DISARM.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np
import pytest

from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware
from protocol import messages as msg
from protocol.spec import Command, CommandStatus, Mode, ParamStatus

from .station import Station

pytestmark = pytest.mark.sim

AMP_N = 0.8
BIT_MS = 20
SEED = 0x1D2B


def _prbs(seed: int, bits: int) -> list[int]:
    """The firmware's sequence: shift the LFSR, then its low bit (1: +, 0: -)."""
    lfsr, out = seed, []
    for _ in range(bits):
        lfsr = (lfsr >> 1) ^ (0xB400 if lfsr & 1 else 0)
        out.append(1 if lfsr & 1 else -1)
    return out


def _law_u(p: msg.Params, t: msg.Telemetry) -> float:
    # The 2-state law on the frame's own estimate (the x gains are 0 in the defaults).
    phi = math.radians(t.kf_angle_deg)
    phidot = math.radians(t.gyro_rate_dps - t.kf_bias_dps)
    return -(p.k_phi * phi + p.k_phidot * phidot)


def test_the_excitation_is_the_documented_prbs_and_stops_at_disarm() -> None:
    robot = SimulatedRobot(ensure_firmware(), config=SimConfig(seed=4, tilt_deg=2.0), fast=True)
    station = Station(robot, truth_hz=100.0)
    try:
        station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
        params = msgspec.structs.replace(
            msg.Params.defaults(), excite_amp_n=AMP_N, excite_bit_ms=BIT_MS, excite_seed=SEED
        )
        ack = station.set_params(params)
        assert ack.status == ParamStatus.OK
        p = ack.params
        assert station.command(Command.ARM).status == CommandStatus.OK
        released = float(robot.wait_event("released", timeout_s=30)["t"])
        station.wait_t(released + 6.0)
        armed = [t for t in station.telemetry() if t.mode == Mode.ARMED]
        excitation = np.array([t.u - _law_u(p, t) for t in armed])
        # Every armed frame carries +-AMP_N exactly (f32 rounding of u and the gains).
        assert np.all(np.abs(np.abs(excitation) - AMP_N) < 2e-3)
        # The iteration of each frame since ARM from its clock (a frame lost on the link
        # leaves no gap in the count), and the bit it belongs to.
        period_us = 1_000_000 // p.loop_hz
        t0 = armed[0].t_us
        index = np.array([((t.t_us - t0) & 0xFFFFFFFF) // period_us for t in armed])
        per_bit = BIT_MS * 1000 // period_us
        bits = int(index[-1]) // per_bit + 1
        assert bits > 250
        want = np.array(_prbs(SEED, bits))[index // per_bit]
        assert np.array_equal(np.sign(excitation).astype(int), want)
        # The robot balanced through it.
        late = [s for s in station.truth if s.t_sim_s > released + 1.0]
        assert max(abs(math.degrees(s.phi_rad)) for s in late) < 5.0
        assert armed[-1].mode == Mode.ARMED and not any(t.fault for t in armed)
        # DISARM: the next frame's u is the law's alone.
        assert station.command(Command.DISARM).status == CommandStatus.OK
        n = len(station.telemetry())
        station.wait_for(lambda: len(station.telemetry()) > n + 50)
        off = [t for t in station.telemetry()[n:] if t.mode != Mode.ARMED]
        assert off
        assert max(abs(t.u - _law_u(p, t)) for t in off) < 2e-3
    finally:
        station.close()
        robot.close()
