"""The status panel text: mode and fault, link health, loop time, versions, recording.

Pure formatting (markdown strings) from a ``LiveStatus``; the app puts the
text into one shared markdown element a few times per second. The loop time
and the wheel speed carry the runaway watch's level
(:mod:`groundstation.ui.runaway_watch`) as a colour and a word, in a span
whose ``data-level`` says it (``ok``, ``amber``, ``red``). Text that comes
from outside the station (file names, reasons) is HTML-escaped: viser's
markdown renders raw HTML, and the status line is every client's.
"""

from __future__ import annotations

import html
from dataclasses import dataclass

from groundstation.ui.control_mode import (
    MODE_LABELS,
    MODE_SHORT,
    POSITION_HOLD,
    fallback_text,
    mode_of,
)
from groundstation.ui.live_model import LiveStatus
from groundstation.ui.runaway_watch import Gauge, Level, RunawayReading
from protocol.messages import Params, Telemetry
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
    return f"**Recording failed:** {html.escape(rec.failure)}" if rec.failure else ""


def applied_force_n(tm: Telemetry, applied: Params | None) -> float:
    """The force the firmware drives the wheels with: u clipped to +-u_max, 0 unless ARMED.

    TELEMETRY's ``u`` is the law's output, computed in every mode; the motors
    run only in ARMED, and there with ``u`` saturated at ``u_max``.
    """
    if tm.mode != Mode.ARMED:
        return 0.0
    u_max = (applied if applied is not None else Params.defaults()).u_max
    return max(-u_max, min(u_max, tm.u))


def force_text(tm: Telemetry, applied: Params | None) -> str:
    """``**u:** applied force`` and, where it differs, what the law computed."""
    force = applied_force_n(tm, applied)
    text = f"**u:** {force:+.2f} N applied"
    if tm.mode != Mode.ARMED:
        return text + f" (motors off; the law computes {tm.u:+.2f} N)"
    if force != tm.u:
        return text + f" (the law's {tm.u:+.2f} N clipped at u_max)"
    return text


def loop_period_us(s: LiveStatus) -> float:
    """The control loop's period: from the HELLO's rate, else the default 500 Hz."""
    loop_hz = s.hello.loop_hz if s.hello is not None and s.hello.loop_hz else None
    return 1e6 / (loop_hz or Params.defaults().loop_hz)


_LEVEL_STYLE: dict[Level, tuple[str, str]] = {
    "ok": ("", ""),
    "amber": ("color:#b35c00;font-weight:600", " high"),
    "red": ("color:#c92a2a;font-weight:700", " near its limit"),
}


def watched(kind: str, level: Level, text: str) -> str:
    """``text`` in the runaway watch's colour and word for ``level``."""
    style, word = _LEVEL_STYLE[level]
    return f'<span data-watch="{kind}" data-level="{level}" style="{style}">{text}{word}</span>'


def _loop_text(tm: Telemetry, period_us: float, gauge: Gauge | None) -> str:
    if gauge is None:  # no watch: this frame alone
        return f"{tm.loop_us} us of {period_us:.0f} us ({100.0 * tm.loop_us / period_us:.0f} %)"
    text = (
        f"{gauge.value:.0f} us of {period_us:.0f} us ({100.0 * gauge.fraction:.0f} %, 1 s median)"
    )
    return watched("loop", gauge.level, text)


def _wheels_text(speed: Gauge | None) -> str:
    if speed is None:
        return ""
    text = (
        f"{speed.value:.2f} m/s, {100.0 * speed.fraction:.0f} % of the runaway limit "
        f"{speed.limit:.2f} m/s"
    )
    return f", **wheels:** {watched('speed', speed.level, text)}"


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


def format_status(
    s: LiveStatus,
    rec: RecordingState,
    *,
    now_s: float,
    sim: bool,
    watch: RunawayReading | None = None,
) -> str:
    """The status panel's markdown (``watch``: the runaway watch's judgement, coloured)."""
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
            f"**Tilt:** {tm.kf_angle_deg:+.2f} deg, {force_text(tm, s.applied)}, "
            f"**J:** {tm.J:.1f}, "
            f"**x:** {s.x_m:+.3f} m, **x_dot:** {s.x_dot_mps:+.3f} m/s"
        )
        period_us = loop_period_us(s)
        lines.append(
            f"**Loop:** {_loop_text(tm, period_us, watch.loop if watch else None)}, "
            f"overruns {tm.overruns}, TX dropped {tm.tx_dropped}"
            + _wheels_text(watch.speed if watch else None)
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
    rows = [
        f"`{t:7.1f}` {level}: {html.escape(text)}" for t, level, text in reversed(s.events[-n:])
    ]
    return "  \n".join(rows)
