"""Link statistics as one frozen value object (owned by the link part)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True, slots=True)
class LinkStats:
    """What the link measured; totals since the session started unless named per second.

    Latency is station receive time minus the robot's send time mapped onto the
    station clock by a running offset + drift fit.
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
