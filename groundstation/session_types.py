"""The session's value objects: results, parameter state, snapshot, options.

Everything here is frozen: the UI and the recorder get these from
``groundstation.session.Session`` and may keep them across threads.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Literal

from groundstation.link.stats import LinkState, LinkStats
from groundstation.listener import SimTruth, StationEvent
from protocol.messages import Hello, Params, Telemetry
from protocol.spec import Command, CommandStatus, Fault, Mode, ParamStatus

if TYPE_CHECKING:
    from groundstation.design.model import LinearModel

__all__ = [
    "CommandOutcome",
    "CommandResult",
    "ParamOutcome",
    "ParamResult",
    "ParamsSnapshot",
    "RecordingStatus",
    "RejectedParams",
    "SessionOptions",
    "SessionSnapshot",
]

ParamOutcome = Literal["applied", "rejected", "timeout", "superseded", "cancelled", "pending"]
"""What became of a parameter set: ``applied`` (acked OK), ``rejected`` (by the robot
or the station), ``timeout`` (no PARAM_ACK after every attempt), ``superseded`` (a newer
set replaced it before its ack), ``cancelled`` (robot rebooted, session closed),
``pending`` (still queued: e.g. the port is gone; it is sent when it returns)."""

CommandOutcome = Literal["ok", "refused", "timeout", "not_connected", "cancelled"]
"""What became of a command: ``refused`` by the robot or, mirroring its rules, the station."""


@dataclass(frozen=True, slots=True)
class SessionOptions:
    """How the session treats parameters and commands.

    Attributes
    ----------
    auto_reapply
        After a robot reboot, re-send the station's desired parameters without asking.
        Off by default: an event asks the user (``Session.reapply_params``).
    param_ack_timeout_s
        Wait for a PARAM_ACK before re-sending the same request (s).
    param_attempts
        Sends of one PARAM_SET before it times out (while connected).
    command_timeout_s
        Wait for a COMMAND_ACK (s); commands are never re-sent (not idempotent).
    buffer_capacity
        Telemetry rows kept for plots: 65536 are 131 s at 500 Hz.
    model
        Nominal model for the station-side gain check (``validate_gains``); ``None``
        lets the gains choose between ``robot_models`` (the 2-state model for
        ``k_x = k_xdot = 0``, else the 4-state one).
    robot_models
        The robot's 2-state and 4-state models (its robot file's: the wheeled robot);
        ``None``: the paper's cart-pendulum (reduced and full).
    check_at_loop_rate
        Also check the gains sampled at the parameter set's ``loop_hz``.
    stats_period_s
        Period of ``on_link_stats`` (s).
    event_history
        Events kept for the snapshot.

    """

    auto_reapply: bool = False
    param_ack_timeout_s: float = 0.3
    param_attempts: int = 3
    command_timeout_s: float = 1.0
    buffer_capacity: int = 65536
    model: LinearModel | None = None
    robot_models: tuple[LinearModel, LinearModel] | None = None
    check_at_loop_rate: bool = True
    stats_period_s: float = 1.0
    event_history: int = 200


@dataclass(frozen=True, slots=True)
class RejectedParams:
    """The last parameter set that was refused, and why.

    Attributes
    ----------
    params
        What was asked for.
    status
        ``NOT_FINITE``, ``OUT_OF_BOUNDS``, ``UNSTABLE`` (station-side design check),
        ``REFUSED_MODE``, ``BAD_LENGTH``.
    field
        Name of the first failing field, ``None`` when not one field.
    reason
        One line.
    station_side
        True when the station refused it (nothing was sent).

    """

    params: Params
    status: ParamStatus
    field: str | None
    reason: str
    station_side: bool


@dataclass(frozen=True, slots=True)
class ParamResult:
    """The answer to one parameter set.

    Attributes
    ----------
    outcome
        See :data:`ParamOutcome`.
    requested
        The set as sent (values rounded to f32, as on the wire).
    applied
        What the robot reports applied after it (``None`` when unknown).
    status
        The robot's (or the station's) ``ParamStatus``; ``PENDING`` while unanswered.
    field
        Name of the failing field, if one.
    reason
        One line.
    request_id
        The PARAM_SET's request id (``None`` when nothing was sent).
    round_trip_s
        First send to ack (s).
    attempts
        How many times it was sent.
    station_side
        True when the station decided (nothing sent, or a timeout).

    """

    outcome: ParamOutcome
    requested: Params
    applied: Params | None
    status: ParamStatus
    field: str | None
    reason: str
    request_id: int | None
    round_trip_s: float | None
    attempts: int
    station_side: bool

    @property
    def ok(self) -> bool:
        """The robot applied it."""
        return self.outcome == "applied"


@dataclass(frozen=True, slots=True)
class CommandResult:
    """The answer to one command.

    Attributes
    ----------
    command
        What was asked.
    outcome
        See :data:`CommandOutcome`.
    status
        The robot's ``CommandStatus`` or the station's mirror of it; ``None`` on a
        timeout, without a link, or when cancelled.
    mode
        Robot mode after the command, when known.
    reason
        One line.
    request_id
        The COMMAND's request id (``None`` when nothing was sent).
    round_trip_s
        Send to ack (s).
    station_side
        True when the station decided without the robot's answer.

    """

    command: Command
    outcome: CommandOutcome
    status: CommandStatus | None
    mode: Mode | None
    reason: str
    request_id: int | None
    round_trip_s: float | None
    station_side: bool

    @property
    def ok(self) -> bool:
        """The robot accepted it."""
        return self.outcome == "ok"


@dataclass(frozen=True, slots=True)
class ParamsSnapshot:
    """Parameter state: what the user wants, what is in flight, what the robot has.

    Attributes
    ----------
    desired
        The last set the user asked for and the station accepted (``None`` before any
        set or PARAM_GET answer).
    pending
        The set sent (or queued while disconnected) and not yet acknowledged.
    pending_request_id
        Its request id.
    applied
        What the robot last reported applied (PARAM_ACK), ``None`` until known.
    applied_hash
        The robot's hash of ``applied``.
    robot_hash
        The parameter hash of the latest HELLO.
    rejected
        The last refused set, with its reason.
    reapply_needed
        The robot rebooted with other parameters than ``desired`` and ``auto_reapply``
        is off: the user decides (``Session.reapply_params``).

    """

    desired: Params | None = None
    pending: Params | None = None
    pending_request_id: int | None = None
    applied: Params | None = None
    applied_hash: int | None = None
    robot_hash: int | None = None
    rejected: RejectedParams | None = None
    reapply_needed: bool = False

    @property
    def verified(self) -> bool:
        """The robot's HELLO hash equals the hash of what the station believes applied."""
        return self.applied_hash is not None and self.robot_hash == self.applied_hash


@dataclass(frozen=True, slots=True)
class RecordingStatus:
    """What the recorder reports to the session (``Session.set_recording_status``).

    Attributes
    ----------
    active
        A recording is running.
    path
        The file being written (``.mcap.part`` while active) or last finished.
    started_ns
        Start time (ns since the Unix epoch), 0 when never started.
    messages
        Messages written so far.
    error
        Last recorder error, empty when none.

    """

    active: bool = False
    path: str | None = None
    started_ns: int = 0
    messages: int = 0
    error: str = ""


@dataclass(frozen=True, slots=True)
class SessionSnapshot:
    """Everything the UI shows, taken at once under the session's lock.

    Attributes
    ----------
    t_ns
        When it was taken (ns since the Unix epoch).
    url
        The robot's port.
    link_state
        ``closed``, ``connecting``, ``handshake``, ``connected``, ``reconnecting``.
    connected
        The robot passed the handshake and the port is open.
    hello
        The robot's latest HELLO (firmware, spec hash, uptime, reset cause...).
    mode, fault
        Latest robot mode and fault (from telemetry, HELLO or COMMAND_ACK).
    telemetry
        Latest TELEMETRY and its receive time ``telemetry_t_ns``.
    params
        Parameter state.
    link
        Link statistics of the last ``on_link_stats`` period.
    recording
        The recorder's status.
    truth
        Latest simulated truth (simulation only).
    reboots
        Robot reboots seen by this session.
    events
        Recent events, oldest first, as ``(t_ns, event)``.
    frames
        Frames handed to listeners.

    """

    t_ns: int
    url: str
    link_state: LinkState
    connected: bool
    hello: Hello | None
    mode: Mode | None
    fault: Fault | None
    telemetry: Telemetry | None
    telemetry_t_ns: int
    params: ParamsSnapshot
    link: LinkStats
    recording: RecordingStatus
    truth: SimTruth | None
    reboots: int
    events: tuple[tuple[int, StationEvent], ...] = field(default=())
    frames: int = 0
