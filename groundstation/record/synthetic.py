"""A synthetic session for tests and benchmarks: real wire messages, as the link delivers them.

Every robot message goes through ``protocol.codec.encode`` and ``decode``,
so values carry the wire's f32 rounding. The plant is a scripted, damped
tilt response (not a simulation): released from ``release_tilt_deg`` at
``release_s``, pushed at each of ``push_s``, with sensor-like noise; enough
to exercise every topic and the overview's settling and push analysis.
"""

from __future__ import annotations

import math
import os
import random
from collections.abc import Iterator, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import msgspec

from groundstation.link.stats import LinkStats
from groundstation.listener import SessionListener, SimTruth, StationEvent
from protocol.codec import Received, decode, encode
from protocol.messages import CommandAck, Event, Hello, Message, ParamAck, Params, Telemetry
from protocol.spec import Command, CommandStatus, EventCode, EventLevel, Mode, ParamStatus

__all__ = ["SessionItem", "SyntheticSession", "play", "record_synthetic"]

Kind = Literal["received", "event", "link", "truth"]


@dataclass(frozen=True, slots=True)
class SessionItem:
    """One call a session makes on its listeners."""

    kind: Kind
    t_ns: int
    payload: Received | StationEvent | LinkStats | SimTruth


@dataclass(frozen=True)
class SyntheticSession:
    """A scripted session.

    Parameters
    ----------
    duration_s : float
        Length of the session (s).
    loop_hz : int
        TELEMETRY rate (Hz).
    t0_ns : int
        Station time of the first frame (ns since the Unix epoch).
    release_s : float
        When the robot is armed (released).
    release_tilt_deg : float
        Tilt at release.
    push_s : tuple of float
        Push times (a ``sim.push`` station event, then a tilt kick).
    seed : int
        Noise seed.
    truth : bool
        Also emit ``SimTruth`` at every frame.
    wire : bool
        Encode and decode every robot message (f32 rounding as on the wire).

    """

    duration_s: float = 10.0
    loop_hz: int = 500
    t0_ns: int = 1_790_000_000_000_000_000
    release_s: float = 1.0
    release_tilt_deg: float = 5.0
    push_s: tuple[float, ...] = (6.0,)
    push_tilt_deg: float = 4.0
    seed: int = 1
    truth: bool = True
    wire: bool = True
    """Round-trip every robot message through the codec (False: ~3x faster generation)."""

    def tilt_deg(self, t_s: float) -> float:
        """The scripted true tilt at ``t_s`` (deg): damped responses to release and pushes."""
        if t_s < self.release_s:
            return self.release_tilt_deg
        tilt = self._response(t_s, self.release_tilt_deg, self.release_s)
        for push in self.push_s:
            if push <= t_s:
                tilt += self._response(t_s, self.push_tilt_deg, push)
        return tilt

    @staticmethod
    def _response(t_s: float, amplitude: float, start_s: float) -> float:
        tau = t_s - start_s
        # A lightly damped second-order decay: ~1.5 s to stay within 1 deg of 5 deg.
        return amplitude * math.exp(-tau / 0.45) * math.cos(2 * math.pi * 0.6 * tau)

    def items(self) -> Iterator[SessionItem]:
        """Every listener call of the session, in time order."""
        rng = random.Random(self.seed)
        seq = 0

        def wire(t_ns: int, message: Message) -> SessionItem:
            nonlocal seq
            if self.wire:
                received = decode(encode(message, seq & 0xFFFF))
            else:
                received = Received(seq & 0xFFFF, message)
            seq += 1
            return SessionItem("received", t_ns, received)

        dt_ns = 1_000_000_000 // self.loop_hz
        frames = round(self.duration_s * self.loop_hz)
        params = Params.defaults()
        yield SessionItem(
            "event", self.t0_ns, StationEvent("info", "link", "connected", "connected to sim")
        )
        hello = Hello(1, 1, 2, 3, 0x1234ABCD, 0xDEADBEEF, self.loop_hz, 1000, 1, 0, 2, 0)
        yield wire(self.t0_ns, hello)
        yield wire(self.t0_ns + 1, ParamAck(1, ParamStatus.OK, 0xFF, params, 0xDEADBEEF))
        gains_s = self.release_s + 1.5
        reject_s = gains_s + 0.25
        new_params = msgspec.structs.replace(params, k_phi=46.5885, k_phidot=6.2051, r=1.0)
        mode = Mode.READY
        enc = 0.0
        pushes = list(self.push_s)
        for i in range(frames):
            t_s = i / self.loop_hz
            t_ns = self.t0_ns + i * dt_ns
            if mode == Mode.READY and t_s >= self.release_s:
                mode = Mode.ARMED
                yield wire(t_ns, CommandAck(2, Command.ARM, CommandStatus.OK, Mode.ARMED))
                yield wire(
                    t_ns, Event(EventCode.MODE_CHANGE, EventLevel.INFO, Mode.ARMED, 0.0, "mode")
                )
            if pushes and t_s >= pushes[0]:
                pushes.pop(0)
                yield SessionItem(
                    "event", t_ns, StationEvent("info", "sim", "push", "push 0.02 N s")
                )
            if i % self.loop_hz == 0 and i:
                frames_sent_total = i
                yield SessionItem(
                    "link",
                    t_ns,
                    LinkStats(
                        connected=True,
                        frames=frames_sent_total,
                        bytes=frames_sent_total * 62,
                        frames_per_s=float(self.loop_hz),
                        bytes_per_s=62.0 * self.loop_hz,
                        lost=0,
                        crc_errors=i // (10 * self.loop_hz),
                        framing_errors=0,
                        latency_ms_p50=1.2,
                        latency_ms_p99=3.4,
                        clock_offset_us=12.5,
                        clock_drift_ppm=-3.0,
                        reconnects=0,
                    ),
                )
                yield wire(
                    t_ns,
                    Hello(
                        1,
                        1,
                        2,
                        3,
                        0x1234ABCD,
                        0xDEADBEEF,
                        self.loop_hz,
                        1000 + round(t_s * 1000),
                        1,
                        0,
                        int(mode),
                        0,
                    ),
                )
            if abs(t_s - gains_s) < 0.5 / self.loop_hz:
                yield wire(t_ns, ParamAck(3, ParamStatus.OK, 0xFF, new_params, 0x0BADCAFE))
            if abs(t_s - reject_s) < 0.5 / self.loop_hz:
                yield wire(t_ns, ParamAck(4, ParamStatus.OUT_OF_BOUNDS, 2, new_params, 0x0BADCAFE))
            phi = self.tilt_deg(t_s)
            armed = mode == Mode.ARMED
            u = -0.3 * phi if armed else 0.0
            enc += u * 2.0
            noise = rng.gauss(0.0, 0.05)
            yield wire(
                t_ns,
                Telemetry(
                    t_us=(1_000_000 + i * (1_000_000 // self.loop_hz)) & 0xFFFFFFFF,
                    ax=rng.randint(-200, 200),
                    ay=0,
                    az=16384,
                    gx=0,
                    gy=rng.randint(-50, 50),
                    gz=0,
                    acc_angle_deg=phi + 4 * noise,
                    gyro_rate_dps=noise * 10,
                    kf_angle_deg=phi + noise,
                    kf_bias_dps=0.25,
                    enc_left=round(enc),
                    enc_right=round(enc) + 1,
                    u=u,
                    J=(t_s - self.release_s) * 10.0 if armed else 0.0,
                    mode=int(mode),
                    fault=0,
                    loop_us=800 + rng.randint(0, 50),
                    overruns=0,
                    tx_dropped=0,
                ),
            )
            if self.truth:
                # The drive as a 3S pack behind two motors would show it: ~0.1 A per N.
                amps = 0.1 * u
                truth = SimTruth(
                    t_s,
                    phi,
                    0.0,
                    enc * 1e-4,
                    0.0,
                    i_left_a=amps,
                    i_right_a=amps,
                    v_batt_v=11.1 - 0.3 * abs(amps),
                    u_delivered_n=u,
                )
                yield SessionItem("truth", t_ns, truth)


def play(listener: SessionListener, items: Iterator[SessionItem]) -> int:
    """Call the listener as the session would; returns the number of calls."""
    n = 0
    for item in items:
        n += 1
        payload = item.payload
        if item.kind == "received":
            assert isinstance(payload, Received)
            listener.on_received(item.t_ns, payload)
        elif item.kind == "event":
            assert isinstance(payload, StationEvent)
            listener.on_event(item.t_ns, payload)
        elif item.kind == "link":
            assert isinstance(payload, LinkStats)
            listener.on_link_stats(item.t_ns, payload)
        else:
            assert isinstance(payload, SimTruth)
            listener.on_truth(item.t_ns, payload)
    return n


def record_synthetic(
    path: str | os.PathLike[str],
    session: SyntheticSession | None = None,
    session_info: Mapping[str, object] | None = None,
) -> Path:
    """Record a synthetic session to ``path`` with the real ``Recorder`` (benchmarks, tests).

    Parameters
    ----------
    path : path
        The ``.mcap`` to write (must not exist).
    session : SyntheticSession, optional
        Default: ``SyntheticSession()`` (10 s).
    session_info : mapping, optional
        The ``session`` metadata.

    Returns
    -------
    Path
        The finished file.

    """
    from groundstation.record.recorder import Recorder

    with Recorder(path, session_info or {"firmware_version": "synthetic"}) as recorder:
        play(recorder, (session or SyntheticSession()).items())
    return recorder.path
