"""The session summary ``groundstation inspect`` prints, from a ``Recording``.

Everything comes from the summary statistics, the metadata and the overview
(see ``overview.py`` for how settling time, push recovery, max tilt and J at
the end are defined), so it is fast on finished files; a file without an
overview attachment has it rebuilt from its messages first.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Final

import msgspec

from groundstation.record.overview import (
    SETTLE_BAND_DEG,
    SETTLE_HOLD_S,
    STEADY_AFTER_S,
    TILT_FROM_ESTIMATE,
    TILT_FROM_TRUTH,
)
from groundstation.record.reader import Recording

__all__ = ["OPERATOR_PREFIX", "OPERATOR_SOURCE", "SessionSummary", "summarize"]

OPERATOR_SOURCE: Final = "ui"
"""The event source of the live UI's operator actions (``ui.push``, ``ui.arm``, ``ui.refused``)."""
OPERATOR_PREFIX: Final = f"{OPERATOR_SOURCE}."
"""Their ``/log`` names start with it (the recorder names an entry ``source.code``)."""


@dataclass(frozen=True)
class SessionSummary:
    """What happened in one recording.

    ``None`` means "not available in this file" (the note says why).
    ``frames_lost_source`` says where ``frames_lost`` comes from: ``link``
    (the link's own count in ``/link``) or ``sequence`` (gaps in the robot's
    sequence numbers seen by the recorder).
    """

    path: Path
    complete: bool
    library: str
    start_utc: str | None
    duration_s: float
    message_count: int
    topics: dict[str, int]
    firmware_version: str | None
    robot_name: str | None
    motor_model: str | None
    frames_lost: int | None
    frames_lost_source: str | None
    crc_errors: int | None
    param_change_count: int
    param_changes: list[dict[str, Any]]
    J_end: float | None
    settling_time_s: float | None
    steady_tilt_deg: float | None
    max_tilt_deg: float | None
    push_count: int
    pushes_recovered: int
    push_recoveries: list[dict[str, Any]]
    releases: list[dict[str, Any]]
    drifts: list[dict[str, Any]]
    overview_rebuilt: bool
    tilt_source: str | None
    operator_actions: list[dict[str, Any]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready dict (``inspect --json``)."""
        data = asdict(self)
        data["path"] = str(self.path)
        data["definitions"] = {
            "tilt": (
                f"{TILT_FROM_TRUTH}: the simulator's true tilt (/sim/truth phi_deg), used when "
                f"the recording has it; {TILT_FROM_ESTIMATE}: the robot's Kalman tilt"
            ),
            "settling_time_s": (
                f"from the first release (arming) to the start of the last stretch with "
                f"|tilt| < {SETTLE_BAND_DEG:g} before the first push, disarm or end, "
                f"held >= {SETTLE_HOLD_S:g} s"
            ),
            "steady_tilt_deg": (
                f"largest |tilt| from {STEADY_AFTER_S:g} s after the first release to "
                "the first push, disarm, fault or end"
            ),
            "push_recoveries": "the same, from each push event to the next push, disarm or end",
            "max_tilt_deg": "largest |tilt| while armed",
            "J_end": "last J of a frame while armed",
            "operator_actions": (
                f"the /log entries whose name starts with {OPERATOR_PREFIX!r}: each action "
                "taken in the live UI, sent or refused, with the client that took it"
            ),
            "drifts": (
                "per armed stretch: wheel position x (encoders) at its end minus at arming "
                "(drift_m), and the largest |x - x at arming| (max_away_m)"
            ),
        }
        return data

    def lines(self) -> list[str]:
        """Human-readable lines (``inspect``)."""

        def fmt(value: float | None, unit: str, digits: int = 3) -> str:
            return "n/a" if value is None else f"{value:.{digits}f}{unit}"

        out = [
            f"file          {self.path}{'' if self.complete else '  (unfinished)'}",
            f"recorded      {self.start_utc or 'n/a'}, {self.duration_s:.3f} s, "
            f"{self.message_count} messages",
            f"firmware      {self.firmware_version or 'n/a'}",
            f"robot         {self.robot_name or 'n/a (no robot file recorded)'}"
            + (f", simulated ({self.motor_model})" if self.motor_model else ""),
            "topics        "
            + (", ".join(f"{t} {n}" for t, n in sorted(self.topics.items())) or "none"),
            f"frames lost   {'n/a' if self.frames_lost is None else self.frames_lost}"
            + (f" (from {self.frames_lost_source})" if self.frames_lost_source else ""),
            f"CRC errors    {'n/a' if self.crc_errors is None else self.crc_errors}",
            f"param changes {self.param_change_count}",
        ]
        for change in self.param_changes:
            out.append(
                f"  t={change['t_s']:9.3f} s  K=({change['k1']:.4f}, {change['k2']:.4f})  "
                f"Q11={change['q11']:g} Q22={change['q22']:g} R={change['r']:g}  "
                f"hash=0x{change['hash']:08x}"
            )
        out += [
            f"J at the end  {fmt(self.J_end, '', 2)}",
            f"tilt          {_TILT_WORDS.get(self.tilt_source or '', 'n/a')}",
            f"settling time {fmt(self.settling_time_s, ' s')}  (arming -> |tilt| < "
            f"{SETTLE_BAND_DEG:g} deg for good, held >= {SETTLE_HOLD_S:g} s)",
            f"steady tilt   {fmt(self.steady_tilt_deg, ' deg', 2)}  (largest |tilt| from "
            f"{STEADY_AFTER_S:g} s after arming to the first push, disarm, fault or end)",
            f"max tilt      {fmt(self.max_tilt_deg, ' deg', 2)}  (largest |tilt| while armed)",
            f"pushes        {self.push_count}, recovered {self.pushes_recovered}  (push -> "
            f"|tilt| < {SETTLE_BAND_DEG:g} deg for good)",
        ]
        for push in self.push_recoveries:
            state = (
                f"recovered in {push['recovery_time_s']:.3f} s"
                if push["recovered"]
                else f"not recovered ({push['ended']})"
            )
            out.append(
                f"  t={push['t_s']:9.3f} s  {state}, max tilt {push['max_tilt_deg']:.2f} deg"
            )
        for d in self.drifts:
            out.append(
                f"drift         t={d['t_s']:9.3f} s  {d['drift_m'] * 100:+.1f} cm over "
                f"{d['armed_s']:.1f} s armed, at most {d['max_away_m'] * 100:.1f} cm away"
            )
        out.append(f"operator      {len(self.operator_actions)} actions")
        for action in self.operator_actions:
            code = action["name"].removeprefix(OPERATOR_PREFIX)
            out.append(f"  t={action['t_s']:9.3f} s  {code:<11} {action['message']}")
        out += [f"note: {note}" for note in self.notes]
        return out


_TILT_WORDS: Final = {
    TILT_FROM_TRUTH: "the simulator's true tilt (/sim/truth) in the numbers below",
    TILT_FROM_ESTIMATE: "the robot's Kalman tilt (kf_angle_deg) in the numbers below",
}


def summarize(recording: Recording) -> SessionSummary:
    """Summarise a recording (rebuilds the overview from the messages when it is missing).

    Parameters
    ----------
    recording : Recording
        An open recording.

    Returns
    -------
    SessionSummary
        The numbers; ``None`` where the file has no data for them.

    """
    overview = recording.load_overview(rebuild=True)
    firmware = recording.session_end.get("firmware_version")
    if firmware in (None, "unknown"):
        firmware = recording.session.get("firmware_version")
    if overview is not None and overview.summary.firmware and firmware in (None, "unknown"):
        firmware = overview.summary.firmware
    frames_lost: int | None = None
    lost_source: str | None = None
    crc_errors: int | None = None
    params: list[dict[str, Any]] = []
    pushes: list[dict[str, Any]] = []
    releases: list[dict[str, Any]] = []
    drifts: list[dict[str, Any]] = []
    actions: list[dict[str, Any]] = []
    j_end = settling = max_tilt = steady = None
    if overview is not None:
        s = overview.summary
        if s.link_lost is not None:
            frames_lost, lost_source = s.link_lost, "link"
        elif s.telemetry_frames and not overview.rebuilt:
            frames_lost, lost_source = s.seq_lost, "sequence"
        crc_errors = s.link_crc_errors
        # Applied sets with consecutive repeats (PARAM_GET answers, re-pushes) dropped.
        for change in overview.params:
            if not params or params[-1]["hash"] != change.hash:
                params.append(msgspec.structs.asdict(change))
        pushes = [msgspec.structs.asdict(p) for p in s.pushes]
        releases = [msgspec.structs.asdict(r) for r in s.releases]
        drifts = [msgspec.structs.asdict(d) for d in s.drifts]
        j_end, settling, max_tilt = s.J_end, s.settling_time_s, s.max_tilt_deg
        steady = s.releases[0].max_tilt_steady_deg if s.releases else None
        actions = [
            msgspec.structs.asdict(e) for e in overview.events if e.name.startswith(OPERATOR_PREFIX)
        ]
    start_utc = (
        datetime.fromtimestamp(recording.start_ns / 1e9, UTC).isoformat(timespec="milliseconds")
        if recording.start_ns
        else None
    )
    return SessionSummary(
        path=recording.path,
        complete=recording.complete,
        library=recording.library,
        start_utc=start_utc,
        duration_s=recording.duration_s,
        message_count=recording.message_count,
        topics={t.topic: t.count for t in recording.topics.values()},
        firmware_version=firmware,
        robot_name=recording.robot.get("name"),
        motor_model=recording.sim.get("motor_model"),
        frames_lost=frames_lost,
        frames_lost_source=lost_source,
        crc_errors=crc_errors,
        param_change_count=len(params),
        param_changes=params,
        J_end=j_end,
        settling_time_s=settling,
        steady_tilt_deg=steady,
        max_tilt_deg=max_tilt,
        push_count=len(pushes),
        pushes_recovered=sum(1 for p in pushes if p["recovered"]),
        push_recoveries=pushes,
        releases=releases,
        drifts=drifts,
        overview_rebuilt=overview.rebuilt if overview is not None else False,
        operator_actions=actions,
        tilt_source=overview.summary.tilt_source if overview is not None else None,
        notes=list(recording.notes),
    )
