"""Typed, immutable wire messages: one msgspec Struct per message of ``protocol.spec``.

The Structs are written out (so type checkers see them); a test checks that
their fields match ``spec.MESSAGES`` name for name, in wire order. They are
``frozen`` and ``array_like`` msgspec Structs: immutable like frozen
dataclasses but built ~20x faster, which is what bounds the decoder's rate
(see ``LINK-NOTES.md``). Enum-valued fields hold plain ``int`` on purpose:
converting to ``IntEnum`` per frame would cost more than the parsing; compare
them with the enums of ``protocol.spec`` (``IntEnum`` equals ``int``).
``gc=False``: the garbage collector does not track them (cheaper to build, and
no full-collection cost for big lists of decoded frames); safe because a
frozen message holds only numbers, strings and other messages, so it can
never be part of a reference cycle.
"""

from __future__ import annotations

import math
import struct
from typing import Any, Final, Self

import msgspec

from protocol.spec import NUDGE_MAX_M, PARAM_FIELDS, CommandStatus, ParamStatus

__all__ = [
    "FIELD_NOT_APPLICABLE",
    "CommandAck",
    "CommandMsg",
    "Event",
    "Hello",
    "Message",
    "ParamAck",
    "ParamGet",
    "ParamSet",
    "Params",
    "Telemetry",
    "check_nudge",
    "check_params",
    "pack_params",
    "params_hash",
    "position_hold",
]

FIELD_NOT_APPLICABLE: Final = 0xFF
"""``ParamAck.field`` when no single field failed."""


class Params(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """The PARAMS block (122 bytes on the wire); see ``spec.PARAM_FIELDS`` for units and bounds."""

    k_x: float
    k_xdot: float
    k_phi: float
    k_phidot: float
    q_x: float
    q_xdot: float
    q_phi: float
    q_phidot: float
    r: float
    kf_q_angle: float
    kf_q_bias: float
    kf_r: float
    u_max: float
    arm_window_deg: float
    tilt_cutoff_deg: float
    wheel_radius_m: float
    loop_hz: int
    enc_cpr: int
    motor_r_ohm: float
    motor_kt_nm_per_a: float
    gear_ratio: float
    gear_eff: float
    motor_friction_nm: float
    batt_v: float
    batt_divider: float
    drive_drop_v: float
    drive_mode: int
    imu_mount: int
    wiring_reversed: int
    wiring_confirmed: int
    wheel_speed_max_mps: float
    excite_amp_n: float
    runaway_ms: int
    excite_bit_ms: int
    excite_seed: int

    @classmethod
    def defaults(cls) -> Self:
        """The default parameter set, with each f32 value rounded to f32.

        Rounded so that a wire round trip returns an equal Struct and the
        hash equals the firmware's (which stores the same f32 values).

        Returns
        -------
        Params
            The defaults of ``spec.PARAM_FIELDS``.

        """
        values: list[Any] = [
            _f32(p.default) if p.wire_type == "f32" else int(p.default) for p in PARAM_FIELDS
        ]
        return cls(*values)


class Hello(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """HELLO 0x01: the robot's heartbeat (at boot and every 1 s)."""

    proto_version: int
    fw_major: int
    fw_minor: int
    fw_patch: int
    spec_hash: int
    param_hash: int
    loop_hz: int
    uptime_ms: int
    param_source: int
    reset_cause: int
    mode: int
    fault: int


class Telemetry(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """TELEMETRY 0x02: one control-loop iteration.

    The drive's four fields (``drive_sat`` .. ``duty_right``) default to 0 so
    that code building frames by hand (test robots, synthetic recordings) need
    not name them; a decoded frame always carries all of them.
    """

    t_us: int
    ax: int
    ay: int
    az: int
    gx: int
    gy: int
    gz: int
    acc_angle_deg: float
    gyro_rate_dps: float
    kf_angle_deg: float
    kf_bias_dps: float
    enc_left: int
    enc_right: int
    u: float
    J: float
    mode: int
    fault: int
    loop_us: int
    overruns: int
    tx_dropped: int
    drive_sat: int = 0
    batt_mv: int = 0
    duty_left: int = 0
    duty_right: int = 0


class ParamAck(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """PARAM_ACK 0x03: answer to PARAM_SET/PARAM_GET with the values now applied."""

    request_id: int
    status: int
    field: int
    params: Params
    param_hash: int


class CommandAck(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """COMMAND_ACK 0x04: answer to COMMAND."""

    request_id: int
    command: int
    status: int
    mode: int


class Event(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """EVENT 0x05: a log line or state change (``text``: ASCII, at most 24 characters)."""

    code: int
    level: int
    arg: int
    value: float
    text: str


class ParamSet(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """PARAM_SET 0x10: the whole parameter set, answered by PARAM_ACK."""

    request_id: int
    params: Params


class ParamGet(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """PARAM_GET 0x11: asks for the current parameters."""

    request_id: int


class CommandMsg(msgspec.Struct, frozen=True, array_like=True, gc=False):
    """COMMAND 0x12: ``command`` is a ``spec.Command``; ``arg``: NUDGE's metres, ARM's override."""

    request_id: int
    command: int
    arg: float


Message = Hello | Telemetry | ParamAck | CommandAck | Event | ParamSet | ParamGet | CommandMsg
"""Any wire message."""

_PARAMS_STRUCT: Final = struct.Struct(
    "<" + "".join("f" if p.wire_type == "f32" else "H" for p in PARAM_FIELDS)
)
_F32: Final = struct.Struct("<f")

_FNV_OFFSET: Final = 2166136261
_FNV_PRIME: Final = 16777619


def _f32(value: float) -> float:
    rounded: float = _F32.unpack(_F32.pack(value))[0]
    return rounded


def pack_params(params: Params) -> bytes:
    """The packed little-endian PARAMS block (122 bytes), as on the wire.

    Parameters
    ----------
    params : Params
        Values; u16 fields must be ints in 0..65535.

    Returns
    -------
    bytes
        The block.

    Raises
    ------
    struct.error
        When a value does not fit its wire type.

    """
    return _PARAMS_STRUCT.pack(*msgspec.structs.astuple(params))


def params_hash(p: Params) -> int:
    r"""FNV-1a (32 bit) over the packed PARAMS block: the parameter hash of HELLO/PARAM_ACK.

    .. math:: h_0 = 2166136261,\quad h_{i+1} = (h_i \oplus b_i) \cdot 16777619 \bmod 2^{32}

    Parameters
    ----------
    p : Params
        The parameter set.

    Returns
    -------
    int
        u32 hash; the firmware's ``proto_params_hash`` gives the same value.

    """
    h = _FNV_OFFSET
    for byte in pack_params(p):
        h = ((h ^ byte) * _FNV_PRIME) & 0xFFFFFFFF
    return h


def check_params(p: Params) -> tuple[ParamStatus, int]:
    """Validate a parameter set the way the firmware does.

    Fields are checked in wire order; f32 values are compared after rounding
    value and bounds to f32, as the firmware compares floats.

    Parameters
    ----------
    p : Params
        The parameter set.

    Returns
    -------
    tuple of (ParamStatus, int)
        ``(OK, 0xFF)`` or the first failure (``NOT_FINITE`` / ``OUT_OF_BOUNDS``)
        and the 0-based index of the failing field.

    """
    for index, (spec, value) in enumerate(
        zip(PARAM_FIELDS, msgspec.structs.astuple(p), strict=True)
    ):
        if spec.wire_type == "f32":
            if not math.isfinite(value):
                return ParamStatus.NOT_FINITE, index
            if abs(value) > 3.4028234663852886e38:
                return ParamStatus.OUT_OF_BOUNDS, index
            v = _f32(value)
            if not _f32(spec.min) <= v <= _f32(spec.max):
                return ParamStatus.OUT_OF_BOUNDS, index
        elif not (isinstance(value, int) and spec.min <= value <= spec.max):
            return ParamStatus.OUT_OF_BOUNDS, index
    return ParamStatus.OK, FIELD_NOT_APPLICABLE


def position_hold(p: Params) -> bool:
    """Whether ``p`` makes the firmware run the x terms (its ``use_x``).

    Any of ``k_x``, ``k_xdot``, ``q_x``, ``q_xdot`` non-zero: the firmware then
    holds its position (unless an encoder fallback dropped the x terms).
    """
    return p.k_x != 0.0 or p.k_xdot != 0.0 or p.q_x != 0.0 or p.q_xdot != 0.0


def check_nudge(arg_m: float) -> CommandStatus:
    """Check NUDGE's argument the way the firmware does.

    The firmware compares ``|arg|`` with ``NUDGE_MAX_M`` after both are
    rounded to f32 (the bound is inclusive); NaN and infinities are refused.

    Parameters
    ----------
    arg_m : float
        The setpoint shift (m).

    Returns
    -------
    CommandStatus
        ``OK`` or ``INVALID_ARG``.

    """
    if not math.isfinite(arg_m) or abs(arg_m) > 3.4028234663852886e38:
        return CommandStatus.INVALID_ARG
    if abs(_f32(arg_m)) > _f32(NUDGE_MAX_M):
        return CommandStatus.INVALID_ARG
    return CommandStatus.OK
