"""The status panel text: mode and fault, link health, loop time, versions, recording.

Pure formatting (markdown strings) from a ``LiveStatus``; the app puts the
text into one shared markdown element a few times per second.
"""

from __future__ import annotations

from dataclasses import dataclass

from groundstation.ui.control_mode import (
    MODE_LABELS,
    MODE_SHORT,
    POSITION_HOLD,
    fallback_text,
    mode_of,
)
from groundstation.ui.live_model import LiveStatus
from protocol.spec import Fault, Mode, ParamSource, ResetCause

_MODE_BADGE = {
    Mode.DISARMED: "DISARMED",
    Mode.CALIBRATING: "CALIBRATING",
    Mode.READY: "READY",
    Mode.ARMED: "**ARMED**",
    Mode.FAULT: "**FAULT**",
}


@dataclass(frozen=True, slots=True)
class RecordingState:
    """What the recorder reports: file, size, duration; ``path`` None when idle."""

    path: str | None = None
    size_bytes: int = 0
    duration_s: float = 0.0
    last_file: str | None = None
    failure: str | None = None
    """Why the last recording failed, with the salvage command; None when it did not."""
    directory: str | None = None
    """Where the next recording goes."""


def recording_failure_text(rec: RecordingState) -> str:
    """``Recording failed: <reason>; salvage with: groundstation salvage <file>`` (markdown)."""
    return f"**Recording failed:** {rec.failure}" if rec.failure else ""


def mode_name(mode: int) -> str:
    """Upper-case mode name, or ``UNKNOWN(n)``."""
    try:
        return Mode(mode).name
    except ValueError:
        return f"UNKNOWN({mode})"


def fault_name(fault: int) -> str:
    """Fault name, or ``UNKNOWN(n)``."""
    try:
        return Fault(fault).name
    except ValueError:
        return f"UNKNOWN({fault})"


def _enum_name(enum: type[ParamSource] | type[ResetCause], value: int) -> str:
    try:
        return enum(value).name.lower()
    except ValueError:
        return str(value)


def control_text(s: LiveStatus) -> str:
    """The control law the robot echoed last: ``4-state (position hold)`` or ``2-state (paper)``."""
    if s.applied is None:
        return "unknown (no parameters echoed yet)"
    mode = mode_of(s.applied)
    if mode == POSITION_HOLD and s.encoder_fallback:
        return f"**2-state ({fallback_text(s.encoder_fallback)})**"
    return f"{MODE_SHORT[mode]} ({MODE_LABELS[mode].split(' (')[0].lower()})"


def format_status(s: LiveStatus, rec: RecordingState, *, now_s: float, sim: bool) -> str:
    """The status panel's markdown."""
    lines: list[str] = []
    tm = s.telemetry
    stale = tm is None or now_s - s.t_received_s > 1.0
    if tm is None:
        lines.append("**Mode:** waiting for telemetry")
    else:
        badge = _MODE_BADGE.get(tm.mode, mode_name(tm.mode))  # type: ignore[call-overload]
        text = f"**Mode:** {badge}"
        if tm.mode == Mode.FAULT or tm.fault:
            text += f" (fault: {fault_name(tm.fault)})"
        if stale:
            text += f" (no telemetry for {now_s - s.t_received_s:.1f} s)"
        lines.append(text + f", **control:** {control_text(s)}")
        lines.append(
            f"**Tilt:** {tm.kf_angle_deg:+.2f} deg, **u:** {tm.u:+.2f} N, **J:** {tm.J:.1f}, "
            f"**x:** {s.x_m:+.3f} m, **x_dot:** {s.x_dot_mps:+.3f} m/s"
        )
        period_us = 1e6 / s.hello.loop_hz if s.hello and s.hello.loop_hz else 2000.0
        lines.append(
            f"**Loop:** {tm.loop_us} us of {period_us:.0f} us "
            f"({100.0 * tm.loop_us / period_us:.0f} %), overruns {tm.overruns}, "
            f"TX dropped {tm.tx_dropped}"
        )
    link = s.link
    if link is None:
        lines.append("**Link:** no statistics yet")
    else:
        state = "up" if link.connected else "**DOWN**"
        lines.append(
            f"**Link:** {state}, {link.frames_per_s:.0f} frames/s, lost {link.lost}, "
            f"CRC errors {link.crc_errors}, latency p50 {link.latency_ms_p50:.1f} ms / "
            f"p99 {link.latency_ms_p99:.1f} ms, reconnects {link.reconnects}"
        )
    h = s.hello
    if h is not None:
        lines.append(
            f"**Firmware:** {h.fw_major}.{h.fw_minor}.{h.fw_patch}, protocol {h.proto_version}, "
            f"params from {_enum_name(ParamSource, h.param_source)}, "
            f"reset cause {_enum_name(ResetCause, h.reset_cause)}, up {h.uptime_ms / 1000:.0f} s"
        )
    if sim and s.truth is not None:
        lines.append(
            f"**Simulation truth:** phi {s.truth.phi_deg:+.2f} deg, x {s.truth.x_m:+.3f} m"
        )
    if rec.path is not None:
        lines.append(
            f"**Recording:** `{rec.path}` ({rec.size_bytes / 1e6:.2f} MB, {rec.duration_s:.0f} s)"
        )
    elif rec.failure:
        lines.append(recording_failure_text(rec))
    else:
        last = f" (last: `{rec.last_file}`)" if rec.last_file else ""
        lines.append(f"**Recording:** off{last}")
    return "  \n".join(lines)


def format_log(s: LiveStatus, n: int = 8) -> str:
    """The last ``n`` events, newest first."""
    if not s.events:
        return "_no events yet_"
    rows = [f"`{t:7.1f}` {level}: {text}" for t, level, text in reversed(s.events[-n:])]
    return "  \n".join(rows)
