"""Station-side parameter checks and the desired / pending / applied bookkeeping.

``check_params_station`` is the station's gate: nothing leaves the station
unless every value is finite and inside ``protocol.spec.PARAM_FIELDS``
bounds (the firmware's own rules, ``protocol.messages.check_params``) and
the gains stabilise the nominal model (``groundstation.design.lqr.validate_gains``).

``ParamsBook`` holds the state; the session calls it under its lock and does
the sending. It is not thread-safe by itself.
"""

from __future__ import annotations

import math
import struct
from concurrent.futures import Future
from dataclasses import dataclass, field
from typing import TYPE_CHECKING

import msgspec

from groundstation.errors import DesignError
from groundstation.session_types import (
    ParamOutcome,
    ParamResult,
    ParamsSnapshot,
    RejectedParams,
)
from protocol.imu_mount import MOUNTS
from protocol.messages import FIELD_NOT_APPLICABLE, ParamAck, Params, check_params, pack_params
from protocol.spec import PARAM_FIELDS, ParamStatus

if TYPE_CHECKING:
    from groundstation.design.model import LinearModel

__all__ = ["GainCache", "InFlight", "ParamsBook", "check_params_station", "field_name", "to_wire"]

_PARAMS_LAYOUT = struct.Struct(
    "<" + "".join("f" if p.wire_type == "f32" else "H" for p in PARAM_FIELDS)
)
_GAIN_FIELDS = ("k_x", "k_xdot", "k_phi", "k_phidot")
_MOUNT_CODES = f"0 {MOUNTS[0].name} .. {len(MOUNTS) - 1} {MOUNTS[-1].name}, protocol/imu_mount.py"


def field_name(index: int) -> str | None:
    """Name of PARAMS field ``index`` (``None`` for 0xFF or out of range)."""
    if index == FIELD_NOT_APPLICABLE or not 0 <= index < len(PARAM_FIELDS):
        return None
    return PARAM_FIELDS[index].name


def to_wire(params: Params) -> Params:
    """The same set as the robot will hold it: f32 values rounded to f32.

    So that what the station calls desired equals, field by field and in hash,
    what the robot acknowledges.
    """
    return Params(*_PARAMS_LAYOUT.unpack(pack_params(params)))


GainCache = dict[tuple[float, ...], str]
"""Design-check verdicts by ``(k_x, k_xdot, k_phi, k_phidot, rate_hz)``: "" when stable."""

_GAIN_CACHE_MAX = 256


def check_params_station(
    params: Params,
    *,
    model: LinearModel | None,
    rate_hz: float | None,
    gain_cache: GainCache | None = None,
) -> tuple[ParamStatus, str | None, str]:
    """Check a set before it may be sent.

    The design check (python-control, tens of ms on a busy 2-core host) runs once per
    distinct gain vector and rate when a ``gain_cache`` is given (one per model),
    so changing only, say, the Kalman noise is cheap.

    Returns
    -------
    tuple of (ParamStatus, str or None, str)
        ``(OK, None, "")`` or the failure: status, failing field, one-line reason.
        ``UNSTABLE`` is the design check (gains that do not stabilise the model).

    """
    values = msgspec.structs.astuple(params)
    for spec, value in zip(PARAM_FIELDS, values, strict=True):
        if isinstance(value, float) and not math.isfinite(value):
            return ParamStatus.NOT_FINITE, spec.name, f"{spec.name} = {value} is not finite"
    try:
        status, index = check_params(params)
    except (TypeError, struct.error) as exc:
        return ParamStatus.OUT_OF_BOUNDS, None, f"parameter set does not fit the wire: {exc}"
    if status != ParamStatus.OK:
        spec = PARAM_FIELDS[index]
        value = values[index]
        if status == ParamStatus.NOT_FINITE:
            reason = f"{spec.name} = {value} is not finite"
        elif spec.name == "imu_mount":
            reason = f"imu_mount = {value} is not a mounting code ({_MOUNT_CODES})"
        else:
            unit = "" if spec.unit in {"-", "WiringFlag"} else f" {spec.unit}"
            reason = f"{spec.name} = {value} is outside [{spec.min:g}, {spec.max:g}]{unit}"
        return ParamStatus(status), spec.name, reason
    from groundstation.design.lqr import validate_gains

    gains = tuple(float(getattr(params, name)) for name in _GAIN_FIELDS)
    key = (*gains, -1.0 if rate_hz is None else rate_hz)
    verdict = None if gain_cache is None else gain_cache.get(key)
    if verdict is None:
        try:
            validate_gains(gains, model=model, rate_hz=rate_hz)
            verdict = ""
        except DesignError as exc:
            verdict = f"gains refused: {exc}"
        if gain_cache is not None:
            if len(gain_cache) >= _GAIN_CACHE_MAX:
                gain_cache.clear()
            gain_cache[key] = verdict
    if verdict:
        return ParamStatus.UNSTABLE, None, verdict
    return ParamStatus.OK, None, ""


@dataclass(eq=False)
class InFlight:
    """A PARAM_SET sent (or queued) and not yet answered."""

    request_id: int
    params: Params
    future: Future[ParamResult]
    attempts: int = 0
    first_sent_ns: int = 0  # monotonic
    deadline_ns: int = 0  # monotonic; 0: send at the next chance
    results: list[ParamResult] = field(default_factory=list)


class ParamsBook:
    """Desired / pending / applied / rejected; one PARAM_SET in flight at a time."""

    def __init__(self) -> None:
        self.desired: Params | None = None
        self.applied: Params | None = None
        self.applied_hash: int | None = None
        self.robot_hash: int | None = None
        self.rejected: RejectedParams | None = None
        self.in_flight: InFlight | None = None
        self.reapply_needed = False

    def snapshot(self) -> ParamsSnapshot:
        """Frozen copy of the state."""
        flight = self.in_flight
        return ParamsSnapshot(
            desired=self.desired,
            pending=None if flight is None else flight.params,
            pending_request_id=None if flight is None else flight.request_id,
            applied=self.applied,
            applied_hash=self.applied_hash,
            robot_hash=self.robot_hash,
            rejected=self.rejected,
            reapply_needed=self.reapply_needed,
        )

    def result(
        self,
        flight: InFlight | None,
        params: Params,
        outcome: ParamOutcome,
        status: ParamStatus,
        reason: str,
        *,
        field_: str | None = None,
        now_ns: int = 0,
        station_side: bool = True,
    ) -> ParamResult:
        """A ``ParamResult`` for ``params`` (and its flight, when it was sent)."""
        round_trip_s = None
        if flight is not None and flight.first_sent_ns and now_ns:
            round_trip_s = (now_ns - flight.first_sent_ns) * 1e-9
        return ParamResult(
            outcome=outcome,
            requested=params,
            applied=self.applied,
            status=status,
            field=field_,
            reason=reason,
            request_id=None if flight is None else flight.request_id,
            round_trip_s=round_trip_s,
            attempts=0 if flight is None else flight.attempts,
            station_side=station_side,
        )

    def reject(
        self, params: Params, status: ParamStatus, field_: str | None, reason: str, *, station: bool
    ) -> None:
        """Record a refusal."""
        self.rejected = RejectedParams(params, status, field_, reason, station)

    def finish(self, flight: InFlight, result: ParamResult) -> None:
        """Resolve a flight's future (once) and forget the flight if it is the current one."""
        if self.in_flight is flight:
            self.in_flight = None
        if not flight.future.done():
            flight.future.set_result(result)

    def on_ack(self, ack: ParamAck, now_ns: int) -> tuple[InFlight | None, ParamResult | None]:
        """A PARAM_ACK: the robot's applied set is the truth; resolve the matching flight."""
        self.applied = ack.params
        self.applied_hash = ack.param_hash
        flight = self.in_flight
        if flight is None or flight.request_id != ack.request_id:
            return None, None
        name = field_name(ack.field)
        try:
            status = ParamStatus(ack.status)
        except ValueError:
            status = ParamStatus.BAD_LENGTH
        if status == ParamStatus.OK:
            self.desired = ack.params
            result = self.result(
                flight,
                flight.params,
                "applied",
                status,
                "applied",
                now_ns=now_ns,
                station_side=False,
            )
        else:
            reason = f"robot refused the parameters: {status.name}" + (f" ({name})" if name else "")
            self.reject(flight.params, status, name, reason, station=False)
            self.desired = ack.params
            result = self.result(
                flight,
                flight.params,
                "rejected",
                status,
                reason,
                field_=name,
                now_ns=now_ns,
                station_side=False,
            )
        self.finish(flight, result)
        return flight, result
