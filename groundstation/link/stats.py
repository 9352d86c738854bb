"""Link statistics as one frozen value object, and the meter that produces it.

The reader thread feeds :class:`LinkMeter` (bytes, frames, sequence numbers,
robot send times); any thread asks it for a :class:`LinkStats` snapshot.
Losses are counted from sequence gaps within one connection: frames missed
while the port was gone are a disconnect, not a loss, and a robot reboot
restarts the sequence without counting a gap.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass
from typing import Literal

import numpy as np

from groundstation.link.clock import ClockFit

__all__ = ["LinkMeter", "LinkState", "LinkStats"]

LinkState = Literal["closed", "connecting", "handshake", "connected", "reconnecting"]

_SEQ_MOD = 1 << 16
_T_US_MOD = 1 << 32


@dataclass(frozen=True, slots=True)
class LinkStats:
    """What the link measured; totals since the session started unless named per second.

    Latency is station receive time minus the robot's send time mapped onto the
    station clock by a running offset + drift fit (see ``groundstation.link.clock``):
    the delay above the fastest frame of the fit window, over the last second.

    Attributes
    ----------
    connected
        The port is open and the robot passed the handshake.
    frames, bytes
        Intact frames and raw bytes received.
    frames_per_s, bytes_per_s
        Rates over the last second.
    lost
        Frames missing from sequence gaps (sum of gap sizes).
    crc_errors, framing_errors
        Frames dropped by the decoder (framing: COBS, length, oversize).
    latency_ms_p50, latency_ms_p99, latency_ms_max
        Delay above the envelope over the last second (ms); 0 without telemetry.
    clock_offset_us
        Station clock (Unix epoch) minus robot clock at the latest robot time (us).
    clock_drift_ppm
        Station clock rate relative to the robot's, minus one (ppm).
    reconnects
        Times the port came back after vanishing.
    state
        ``closed``, ``connecting``, ``handshake``, ``connected`` or ``reconnecting``.
    url
        The port (device path or pyserial URL).
    seq_gaps
        Number of sequence gaps (each may hide several frames).
    version_errors, unknown_ids
        Frames with a foreign protocol version or an unknown message id.
    reboots
        Robot reboots detected.
    last_frame_age_s
        Time since the last intact frame (s); ``inf`` before the first.
    clock_fit_points
        Envelope points behind the clock fit (0: no fit yet).

    """

    connected: bool
    frames: int
    bytes: int
    frames_per_s: float
    bytes_per_s: float
    lost: int
    crc_errors: int
    framing_errors: int
    latency_ms_p50: float
    latency_ms_p99: float
    clock_offset_us: float
    clock_drift_ppm: float
    reconnects: int
    state: LinkState = "closed"
    url: str = ""
    seq_gaps: int = 0
    version_errors: int = 0
    unknown_ids: int = 0
    reboots: int = 0
    latency_ms_max: float = 0.0
    last_frame_age_s: float = float("inf")
    clock_fit_points: int = 0


@dataclass(frozen=True, slots=True)
class DecoderCounts:
    """Error counters taken from a stream decoder (summed over reconnects by the meter)."""

    crc_errors: int = 0
    framing_errors: int = 0
    version_errors: int = 0
    unknown_ids: int = 0


class LinkMeter:
    """Counts what the reader thread sees; thread-safe.

    Parameters
    ----------
    url
        Reported in the stats.
    clock
        The clock fit to feed (one is made when omitted).

    """

    def __init__(self, url: str, clock: ClockFit | None = None) -> None:
        self._url = url
        self.clock = clock if clock is not None else ClockFit()
        self._lock = threading.Lock()
        self._frames = 0
        self._bytes = 0
        self._lost = 0
        self._gaps = 0
        self._reconnects = 0
        self._reboots = 0
        self._last_seq: int | None = None
        self._last_t_us: int | None = None
        self._robot_us = 0  # unwrapped robot time (us)
        self._errors_done = DecoderCounts()  # from decoders of earlier connections
        self._errors_now = DecoderCounts()  # from the current decoder
        self._last_frame_mono_ns: int | None = None
        self._rate_samples: deque[tuple[int, int, int]] = deque(maxlen=16)
        self._state: LinkState = "closed"
        # The epoch-minus-monotonic offset, to report the clock offset on the epoch.
        self._epoch_minus_mono_ns = time.time_ns() - time.monotonic_ns()

    # -- fed by the reader thread -------------------------------------------------
    def set_state(self, state: LinkState) -> None:
        """The link's state (reported in the stats)."""
        with self._lock:
            self._state = state

    def on_bytes(self, count: int, mono_ns: int) -> None:
        """``count`` raw bytes were read at monotonic time ``mono_ns``."""
        with self._lock:
            self._bytes += count
            samples = self._rate_samples
            if not samples or mono_ns - samples[-1][0] >= 100_000_000:
                samples.append((mono_ns, self._frames, self._bytes))

    def on_frame(self, seq: int, mono_ns: int) -> None:
        """An intact frame with sequence number ``seq`` arrived."""
        with self._lock:
            self._frames += 1
            self._last_frame_mono_ns = mono_ns
            last = self._last_seq
            if last is not None:
                gap = (seq - last - 1) % _SEQ_MOD
                if gap:
                    self._gaps += 1
                    # A jump back (half the range or more) is a duplicate or a restart:
                    # it loses nothing (the codec's DecoderStats convention).
                    if gap < _SEQ_MOD // 2:
                        self._lost += gap
            self._last_seq = seq

    def on_robot_time(self, t_us: int, mono_ns: int) -> bool:
        """A telemetry send time; returns False when the robot clock went backwards.

        ``t_us`` is the robot's u32 microsecond clock: it is unwrapped here. A step
        back (not a wrap) resets the clock fit, since the robot restarted its clock.
        """
        with self._lock:
            last = self._last_t_us
            self._last_t_us = t_us
            if last is None:
                self._robot_us = t_us
            else:
                step = (t_us - last) % _T_US_MOD
                if step >= _T_US_MOD // 2:
                    self._robot_us = t_us
                    self.clock.reset()
                    self.clock.add(t_us * 1e-6, mono_ns * 1e-9)
                    return False
                self._robot_us += step
            robot_s = self._robot_us * 1e-6
        self.clock.add(robot_s, mono_ns * 1e-9)
        return True

    def restart_sequence(self) -> None:
        """Forget the last sequence number and robot time (reconnect or reboot)."""
        with self._lock:
            self._last_seq = None
            self._last_t_us = None
        self.clock.reset()

    def on_reconnect(self) -> None:
        """The port came back."""
        with self._lock:
            self._reconnects += 1

    def on_reboot(self) -> None:
        """The robot rebooted: its sequence and clock restart."""
        with self._lock:
            self._reboots += 1
        self.restart_sequence()

    def set_decoder_counts(self, counts: DecoderCounts) -> None:
        """The current decoder's totals."""
        with self._lock:
            self._errors_now = counts

    def retire_decoder(self) -> None:
        """The current decoder is replaced: keep its counts."""
        with self._lock:
            done, now = self._errors_done, self._errors_now
            self._errors_done = DecoderCounts(
                done.crc_errors + now.crc_errors,
                done.framing_errors + now.framing_errors,
                done.version_errors + now.version_errors,
                done.unknown_ids + now.unknown_ids,
            )
            self._errors_now = DecoderCounts()

    # -- read by anyone ------------------------------------------------------------
    def snapshot(self, *, refit: bool = True) -> LinkStats:
        """The current statistics (refits the clock unless told not to)."""
        mono_ns = time.monotonic_ns()
        mapping = self.clock.refit() if refit else self.clock.mapping()
        latencies_ms = self.clock.latencies_s(mono_ns * 1e-9 - 1.0) * 1e3
        with self._lock:
            frames_per_s, bytes_per_s = self._rates(mono_ns)
            done, now = self._errors_done, self._errors_now
            age_s = (
                float("inf")
                if self._last_frame_mono_ns is None
                else max(0.0, (mono_ns - self._last_frame_mono_ns) * 1e-9)
            )
            robot_s = self._robot_us * 1e-6
            state = self._state
            frames, nbytes, lost, gaps = self._frames, self._bytes, self._lost, self._gaps
            reconnects, reboots = self._reconnects, self._reboots
        if latencies_ms.size:
            p50, p99 = (float(v) for v in np.percentile(latencies_ms, [50.0, 99.0]))
            worst = float(np.max(latencies_ms))
        else:
            p50 = p99 = worst = 0.0
        offset_us = 0.0
        if mapping.points or mapping.offset_s:
            station_mono_s = float(mapping.to_station_s(robot_s))
            offset_us = (station_mono_s - robot_s) * 1e6 + self._epoch_minus_mono_ns * 1e-3
        return LinkStats(
            connected=state == "connected",
            frames=frames,
            bytes=nbytes,
            frames_per_s=frames_per_s,
            bytes_per_s=bytes_per_s,
            lost=lost,
            crc_errors=done.crc_errors + now.crc_errors,
            framing_errors=done.framing_errors + now.framing_errors,
            latency_ms_p50=p50,
            latency_ms_p99=p99,
            clock_offset_us=offset_us,
            clock_drift_ppm=mapping.drift * 1e6,
            reconnects=reconnects,
            state=state,
            url=self._url,
            seq_gaps=gaps,
            version_errors=done.version_errors + now.version_errors,
            unknown_ids=done.unknown_ids + now.unknown_ids,
            reboots=reboots,
            latency_ms_max=worst,
            last_frame_age_s=age_s,
            clock_fit_points=mapping.points,
        )

    def _rates(self, mono_ns: int) -> tuple[float, float]:
        """Frames/s and bytes/s over about the last second; caller holds the lock."""
        samples = self._rate_samples
        if not samples:
            return 0.0, 0.0
        base = samples[-1]  # when all are old: the rate since the last one
        for sample in samples:
            if mono_ns - sample[0] <= 1_100_000_000:
                base = sample
                break
        dt_s = (mono_ns - base[0]) * 1e-9
        if dt_s < 0.05:
            return 0.0, 0.0
        return (self._frames - base[1]) / dt_s, (self._bytes - base[2]) / dt_s
