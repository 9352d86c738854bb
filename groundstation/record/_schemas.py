"""The MCAP topics of a session: one msgspec Struct per topic and its JSON Schema.

Each Struct is the single source of its topic's fields; the JSON Schema the
recorder registers is derived from it (field name, JSON type) plus a
description table carrying the units. Foxglove's well-known schemas
(``foxglove.FrameTransform``, ``foxglove.Log``, ``foxglove.SceneUpdate``) are
vendored verbatim from ``@foxglove/schemas`` 2.1.0 (MIT, see
``foxglove/LICENSE``) and loaded from the JSON files beside this module.

Topic field names follow ``ARCHITECTURE.md``; ``/params`` uses the paper's
names for the LQR entries: ``k1 = k_phi`` (N/rad), ``k2 = k_phidot``
(N s/rad), ``q11 = q_phi``, ``q22 = q_phidot``.

``f32_shortest`` gives a float at the precision the robot has: its numbers
are float32, and the shortest decimal that reads back as the same float32 has
at most 9 significant digits, not the 17 of the float64 Python holds.
``f32_shortest_array`` does the same for many values at once (a chunk's
worth of frames) at a tenth of the CPU per value.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass
from functools import cache
from pathlib import Path
from typing import Any, Final

import msgspec
import numpy as np
import numpy.typing as npt

from protocol.spec import PARAM_FIELDS

__all__ = [
    "FOXGLOVE_SCHEMAS",
    "TOPICS",
    "FrameTransformMsg",
    "ImuRecord",
    "LinkRecord",
    "LogMsg",
    "ParamsRecord",
    "Quaternion",
    "TelemetryRecord",
    "Time",
    "TopicSpec",
    "TruthRecord",
    "Vector3",
    "f32_shortest",
    "f32_shortest_array",
    "schema_bytes",
]

_FOXGLOVE_DIR: Final = Path(__file__).with_name("foxglove")

_F32: Final = struct.Struct("<f")
_pack_f32: Final = _F32.pack
_unpack_f32: Final = _F32.unpack
_F32_MAX: Final = 3.4028234663852886e38
_SHORT_REPR: Final = 8
_POW10: Final = np.array([float(f"1e{i}") for i in range(23)])
"""The powers of ten a float64 holds exactly: a decimal N / 10**k from them is exact."""


def f32_shortest(value: float) -> float:
    """``value`` rounded to float32, as the double that prints as its shortest decimal.

    Parameters
    ----------
    value : float
        Any float (a TELEMETRY field is float32 already).

    Returns
    -------
    float
        The double nearest to the shortest decimal (at most 9 significant
        digits) that reads back as ``value``'s float32; its ``repr`` (and
        msgspec's JSON) is that decimal. Non-finite values and
        values beyond the float32 range are returned unchanged.

    Examples
    --------
    >>> f32_shortest(0.10000000149011612)
    0.1
    >>> f32_shortest(3.6201882362365723)
    3.6201882

    """
    if not -_F32_MAX <= value <= _F32_MAX:
        return value  # inf, nan, beyond float32: nothing to shorten
    bits = _pack_f32(value)
    target: float = _unpack_f32(bits)[0]
    if len(repr(target)) <= _SHORT_REPR:
        return target  # a round value (0.25, -1.5, 140.0): its repr is short already
    # Most float32 values need 7 or 8 digits: try 7 first, then fewer or more. A
    # candidate is right when it packs to the same four bytes.
    short = float("%.7g" % target)  # noqa: UP031 (printf is the cheapest formatter here)
    if _pack_f32(short) != bits:
        short = float("%.8g" % target)  # noqa: UP031
        return short if _pack_f32(short) == bits else float("%.9g" % target)  # noqa: UP031
    for digits in range(6, 0, -1):
        shorter = float("%.*g" % (digits, target))  # noqa: UP031
        if _pack_f32(shorter) != bits:
            break
        short = shorter
    return short


def _rounded(value: npt.NDArray[np.float64], exp: npt.NDArray[np.int64], digits: int) -> Any:
    """``value`` at ``digits`` significant digits: the double nearest that decimal.

    The decimal is N / 10**k with N an integer and 10**k exact, so the one
    rounding of the division gives the nearest double; NaN where 10**k is not
    exact (``f32_shortest`` takes those).
    """
    places = digits - 1 - exp
    if len(places) and places.min() >= 0 and places.max() < len(_POW10):
        scale = _POW10[places]
        return np.round(value * scale) / scale
    scale = _POW10[np.minimum(np.abs(places), len(_POW10) - 1)]
    out = np.where(places >= 0, np.round(value * scale) / scale, np.round(value / scale) * scale)
    out[np.abs(places) >= len(_POW10)] = np.nan
    return out


def f32_shortest_array(values: npt.ArrayLike) -> npt.NDArray[np.float64]:
    """``f32_shortest`` of every value, vectorised.

    Parameters
    ----------
    values : array_like of float
        Any floats.

    Returns
    -------
    numpy.ndarray of float64
        ``f32_shortest(v)`` for each ``v``, in order.

    """
    given = np.asarray(values, dtype=np.float64)
    out = given.copy()
    fits = np.flatnonzero(np.abs(given) <= _F32_MAX)  # not inf, nan, beyond float32
    target = given[fits].astype(np.float32)
    out[fits] = target
    nonzero = target != 0
    where, target = fits[nonzero], target[nonzero]
    value = target.astype(np.float64)
    exp = np.floor(np.log10(np.abs(value))).astype(np.int64)
    with np.errstate(over="ignore", invalid="ignore"):
        # As the scalar: 7 digits first, then fewer for the values they fit, else more.
        best = _rounded(value, exp, 7)
        fit7 = best.astype(np.float32) == target
        best[~fit7] = np.nan
        sel = np.flatnonzero(fit7)
        for digits in range(6, 0, -1):
            shorter = _rounded(value[sel], exp[sel], digits)
            fit = shorter.astype(np.float32) == target[sel]
            best[sel[fit]] = shorter[fit]
            sel = sel[fit]
        rest = np.flatnonzero(~fit7)
        for digits in (8, 9):
            more = _rounded(value[rest], exp[rest], digits)
            fit = more.astype(np.float32) == target[rest]
            best[rest[fit]] = more[fit]
            rest = rest[~fit]
    for i in np.flatnonzero(np.isnan(best)):
        best[i] = f32_shortest(float(value[i]))
    out[where] = best
    return out


class TelemetryRecord(msgspec.Struct, gc=False):
    """``/telemetry``: one control-loop frame (TELEMETRY) as the robot computed it."""

    seq: int
    t_mcu_us: int
    acc_angle_deg: float
    gyro_rate_dps: float
    kf_angle_deg: float
    kf_bias_dps: float
    u: float
    J: float
    mode: str
    fault: str
    enc_left: int
    enc_right: int
    x_m: float
    x_dot_mps: float
    loop_us: int
    overruns: int
    tx_dropped: int
    drive_sat: int
    batt_mv: int
    duty_left: int
    duty_right: int


class ImuRecord(msgspec.Struct, gc=False):
    """``/imu/raw``: the raw MPU6050 counts of the same frame."""

    seq: int
    t_mcu_us: int
    ax: int
    ay: int
    az: int
    gx: int
    gy: int
    gz: int


class ParamsRecord(msgspec.Struct, gc=False):
    """``/params``: the parameter set the robot acknowledged as applied (PARAM_ACK, OK)."""

    request_id: int
    status: str
    hash: int
    k1: float
    k2: float
    q11: float
    q22: float
    r: float
    kf_q_angle: float
    kf_q_bias: float
    kf_r: float
    loop_hz: int
    k_x: float
    k_xdot: float
    q_x: float
    q_xdot: float
    u_max: float
    arm_window_deg: float
    tilt_cutoff_deg: float
    wheel_radius_m: float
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
    runaway_ms: int
    excite_amp_n: float
    excite_bit_ms: int
    excite_seed: int


class LinkRecord(msgspec.Struct, gc=False):
    """``/link``: the link statistics, once a second (totals since the session started)."""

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
    state: str
    seq_gaps: int
    reboots: int
    version_errors: int
    unknown_ids: int
    latency_ms_max: float


class TruthRecord(msgspec.Struct, gc=False):
    """``/sim/truth``: the simulated plant's true state (simulation only)."""

    t_sim_s: float
    phi_deg: float
    phi_dot_dps: float
    x_m: float
    x_dot_mps: float
    i_left_a: float
    i_right_a: float
    v_batt_v: float
    u_delivered_n: float


class Time(msgspec.Struct, gc=False):
    """Foxglove ``time``: seconds and nanoseconds since the Unix epoch."""

    sec: int
    nsec: int


class Vector3(msgspec.Struct, gc=False):
    """``foxglove.Vector3`` (m)."""

    x: float
    y: float
    z: float


class Quaternion(msgspec.Struct, gc=False):
    """``foxglove.Quaternion``."""

    x: float
    y: float
    z: float
    w: float


class FrameTransformMsg(msgspec.Struct, gc=False):
    """``foxglove.FrameTransform``: the child frame's pose in the parent frame."""

    timestamp: Time
    parent_frame_id: str
    child_frame_id: str
    translation: Vector3
    rotation: Quaternion


class LogMsg(msgspec.Struct, gc=False):
    """``foxglove.Log``; ``name`` is ``"<source>.<code>"`` (e.g. ``"sim.push"``)."""

    timestamp: Time
    level: int
    message: str
    name: str
    file: str
    line: int


_SPEC_DESCRIBED: Final = frozenset(
    (
        "imu_mount",
        "wiring_reversed",
        "wiring_confirmed",
        "wheel_speed_max_mps",
        "runaway_ms",
        "excite_amp_n",
        "excite_bit_ms",
        "excite_seed",
    )
)
"""``/params`` fields whose description is the spec's own line."""

_DESCRIPTIONS: Final[dict[str, str]] = {
    "seq": "frame sequence number of the robot's link (u16, wraps at 65536)",
    "t_mcu_us": "robot clock at the control-loop iteration (us, u32, wraps)",
    "acc_angle_deg": "tilt from the accelerometer alone (deg)",
    "gyro_rate_dps": "gyro pitch rate (deg/s)",
    "kf_angle_deg": "Kalman-filtered tilt phi (deg)",
    "kf_bias_dps": "Kalman gyro bias estimate (deg/s)",
    "u": "control input: force on the cart of the paper's model (N)",
    "J": "accumulated LQR cost since arming (dimensionless)",
    "mode": "controller mode: disarmed, calibrating, ready, armed, fault",
    "fault": "latched fault: none, tilt, imu_timeout, imu_whoami, overrun, encoder, watchdog",
    "enc_left": "left wheel encoder (counts, quadrature x4)",
    "enc_right": "right wheel encoder (counts, quadrature x4)",
    "x_m": "travel along x (m): /telemetry from the mean encoder count, /sim/truth true",
    "x_dot_mps": "speed along x (m/s): /telemetry low-passed (20 ms), /sim/truth true",
    "loop_us": "CPU time of the control-loop iteration (us)",
    "overruns": "control-loop overruns since boot (total)",
    "tx_dropped": "frames dropped on a full TX buffer since boot (total)",
    "drive_sat": "iterations the drive clipped a wheel's duty to +-1 since arming (u16, wraps)",
    "batt_mv": "battery voltage the drive uses: ADC1 through the divider, or batt_v (mV)",
    "duty_left": "signed PWM duty of the left motor, + forward (1/255)",
    "duty_right": "signed PWM duty of the right motor, + forward (1/255)",
    "ax": "raw accelerometer x (counts)",
    "ay": "raw accelerometer y (counts)",
    "az": "raw accelerometer z (counts)",
    "gx": "raw gyro x (counts)",
    "gy": "raw gyro y (counts)",
    "gz": "raw gyro z (counts)",
    "request_id": "request id of the PARAM_SET/PARAM_GET this acknowledges",
    "status": "acknowledgement status (ok)",
    "hash": "FNV-1a parameter hash (u32)",
    "k1": "LQR gain on phi, k_phi (N/rad)",
    "k2": "LQR gain on phi_dot, k_phidot (N s/rad)",
    "q11": "LQR weight Q11 on phi (q_phi)",
    "q22": "LQR weight Q22 on phi_dot (q_phidot)",
    "r": "LQR weight R on u",
    "kf_q_angle": "Kalman Q_angle (deg^2/s)",
    "kf_q_bias": "Kalman Q_bias ((deg/s)^2/s)",
    "kf_r": "Kalman R (deg^2)",
    "loop_hz": "control-loop rate (Hz)",
    "k_x": "LQR gain on x (N/m)",
    "k_xdot": "LQR gain on x_dot (N s/m)",
    "q_x": "LQR weight on x",
    "q_xdot": "LQR weight on x_dot",
    "u_max": "u at full PWM duty (N)",
    "arm_window_deg": "arming allowed within this tilt (deg)",
    "tilt_cutoff_deg": "disarm beyond this tilt (deg)",
    "wheel_radius_m": "wheel radius (m)",
    "enc_cpr": "encoder counts per wheel revolution",
    "motor_r_ohm": "motor armature resistance R_a (ohm)",
    "motor_kt_nm_per_a": "motor torque constant k_t = k_e (N m/A)",
    "gear_ratio": "gearbox ratio G, motor turns per wheel turn",
    "gear_eff": "gearbox efficiency eta",
    "motor_friction_nm": "Coulomb friction at the motor shaft, compensated by the drive (N m)",
    "batt_v": "battery voltage the drive assumes without a divider (V)",
    "batt_divider": "battery divider ratio V_batt / V_pin on ADC1 (0: none wired)",
    "drive_drop_v": "H-bridge voltage drop (V)",
    "drive_mode": "drive: 0 duty = u / u_max (force source), 1 DC-motor model",
    # the wiring, the runaway guard and the identification's excitation: as the spec says
    **{f.name: f"{f.doc} ({f.unit})" for f in PARAM_FIELDS if f.name in _SPEC_DESCRIBED},
    "connected": "the serial link is open and the robot answered",
    "frames": "frames received (total)",
    "bytes": "bytes received (total)",
    "frames_per_s": "frames received in the last second (1/s)",
    "bytes_per_s": "bytes received in the last second (B/s)",
    "lost": "frames lost, from sequence gaps (total)",
    "crc_errors": "frames with a bad CRC (total)",
    "framing_errors": "COBS/length/oversize errors (total)",
    "latency_ms_p50": "frame latency, median (ms)",
    "latency_ms_p99": "frame latency, 99th percentile (ms)",
    "clock_offset_us": "robot-to-station clock offset (us)",
    "clock_drift_ppm": "robot clock drift (ppm)",
    "reconnects": "reconnects since the session started",
    "state": "link state: closed, connecting, handshake, connected, reconnecting",
    "seq_gaps": "sequence gaps (each may hide several frames, total)",
    "reboots": "robot reboots detected (total)",
    "version_errors": "frames of another protocol version (total)",
    "unknown_ids": "frames with an unknown message id (total)",
    "latency_ms_max": "frame latency, maximum over the last second (ms)",
    "t_sim_s": "simulation time (s)",
    "phi_deg": "true tilt (deg)",
    "phi_dot_dps": "true tilt rate (deg/s)",
    "i_left_a": "left motor's armature current (A; 0 with the ideal force source)",
    "i_right_a": "right motor's armature current (A)",
    "v_batt_v": "battery terminal voltage, sagging under the motors' current (V)",
    "u_delivered_n": "force-equivalent the wheels put on the ground, friction included (N)",
}

_JSON_TYPES: Final[dict[type, str]] = {
    int: "integer",
    float: "number",
    str: "string",
    bool: "boolean",
}


def _struct_schema(struct: type[msgspec.Struct], title: str) -> dict[str, Any]:
    properties: dict[str, Any] = {}
    for field in msgspec.structs.fields(struct):
        kind = field.type
        if not isinstance(kind, type) or kind not in _JSON_TYPES:
            msg = f"{struct.__name__}.{field.name}: no JSON type for {kind!r}"
            raise TypeError(msg)
        properties[field.name] = {
            "type": _JSON_TYPES[kind],
            "description": _DESCRIPTIONS[field.name],
        }
    return {
        "title": title,
        "description": (struct.__doc__ or "").strip(),
        "type": "object",
        "properties": properties,
        "required": list(properties),
    }


@dataclass(frozen=True, slots=True)
class TopicSpec:
    """A topic the recorder registers: its schema name and JSON Schema text."""

    topic: str
    schema_name: str
    schema: bytes


@cache
def _foxglove_schema(title: str) -> bytes:
    return (_FOXGLOVE_DIR / f"{title}.json").read_bytes()


def schema_bytes(title: str) -> bytes:
    """The JSON Schema text registered for a schema name.

    Parameters
    ----------
    title : str
        ``"foxglove.FrameTransform"``, ``"foxglove.Log"``, ``"foxglove.SceneUpdate"``
        or one of ``groundstation.*`` of ``TOPICS``.

    Returns
    -------
    bytes
        UTF-8 JSON.

    """
    if title.startswith("foxglove."):
        return _foxglove_schema(title)
    for spec in TOPICS:
        if spec.schema_name == title:
            return spec.schema
    msg = f"unknown schema {title!r}"
    raise KeyError(msg)


FOXGLOVE_SCHEMAS: Final = ("foxglove.FrameTransform", "foxglove.Log", "foxglove.SceneUpdate")
"""Vendored Foxglove schema names."""


def _own(topic: str, struct: type[msgspec.Struct], title: str) -> TopicSpec:
    text = json.dumps(_struct_schema(struct, title), indent=1).encode()
    return TopicSpec(topic, title, text)


def _vendored(topic: str, title: str) -> TopicSpec:
    return TopicSpec(topic, title, _foxglove_schema(title))


TOPICS: Final[tuple[TopicSpec, ...]] = (
    _own("/telemetry", TelemetryRecord, "groundstation.Telemetry"),
    _own("/imu/raw", ImuRecord, "groundstation.ImuRaw"),
    _own("/params", ParamsRecord, "groundstation.Params"),
    _own("/link", LinkRecord, "groundstation.LinkStats"),
    _vendored("/tf", "foxglove.FrameTransform"),
    _vendored("/scene", "foxglove.SceneUpdate"),
    _vendored("/log", "foxglove.Log"),
    _own("/sim/truth", TruthRecord, "groundstation.SimTruth"),
)
"""Every topic of a session recording, registered at start in this order."""
