"""The one definition of the wire protocol: ids, enumerations, fields, bounds.

Everything else is derived from the tables in this module: the msgspec
Structs (``protocol.messages``), the codec's ``struct`` layouts
(``protocol.codec``), the firmware's C header (``protocol.codegen`` writes
``protocol/c/proto_gen.h``/``.c``) and the byte tables of ``SPEC.md`` (a
test checks that it names every field).

Framing (see ``SPEC.md``): on the wire a frame is ``COBS(body) | crc3 | 0x00``
with ``body = header | payload``; the header is ``version:u8, msg_id:u8,
seq:u16 LE``; payloads are fixed-length, packed, little-endian; the CRC is
CRC-16/CCITT-FALSE over the COBS-encoded body, sent as three zero-free bytes.
"""

from __future__ import annotations

import hashlib
import json
import struct
from dataclasses import dataclass
from enum import IntEnum
from typing import Final, Literal

from protocol.imu_mount import MOUNTS

__all__ = [
    "ARM_ARG_UNCONFIRMED_WIRING",
    "BODY_MAX",
    "CRC_SIZE",
    "ENCODED_MAX",
    "HEADER_SIZE",
    "MESSAGES",
    "MESSAGES_BY_ID",
    "MODE_NAMES",
    "MOTOR_TEST_DUTY_MAX",
    "MOTOR_TEST_HOLD_MS",
    "NUDGE_MAX_M",
    "PARAMS_SIZE",
    "PARAM_FIELDS",
    "PROTOCOL_VERSION",
    "SPEC_HASH",
    "TEXT_SIZE",
    "WIRE_FORMATS",
    "WIRE_SIZES",
    "Command",
    "CommandStatus",
    "Direction",
    "EventCode",
    "EventLevel",
    "Fault",
    "Field",
    "MessageSpec",
    "Mode",
    "MsgId",
    "ParamField",
    "ParamSource",
    "ParamStatus",
    "ResetCause",
    "WireType",
    "WiringFlag",
    "canonical_json",
    "payload_size",
]

PROTOCOL_VERSION: Final = 4
"""Header byte 0. A receiver rejects frames of any other version."""

HEADER_SIZE: Final = 4
"""``version:u8, msg_id:u8, seq:u16 LE``."""

CRC_SIZE: Final = 3
"""crc3: the CRC-16 of the encoded body as three 7-bit bytes with the top bit set."""

BODY_MAX: Final = 140
"""Longest body (header + payload) a receiver accepts: PARAM_ACK (134 bytes) with room to spare.

Version 3 grew it from 94 when the drive's motor constants joined the PARAMS block, version 4
from 120 for the wiring, the runaway guard and the identification excitation.
"""

ENCODED_MAX: Final = BODY_MAX + 1 + CRC_SIZE
"""Longest frame on the wire without its delimiter: COBS of a maximal body (one code
byte per 254 bytes, so +1 here), then crc3."""

TEXT_SIZE: Final = 24
"""Bytes of the NUL-padded ASCII text of an EVENT."""


class MsgId(IntEnum):
    """Message ids (header byte 1). 0x0X: robot -> station, 0x1X: station -> robot."""

    HELLO = 0x01
    TELEMETRY = 0x02
    PARAM_ACK = 0x03
    COMMAND_ACK = 0x04
    EVENT = 0x05
    PARAM_SET = 0x10
    PARAM_GET = 0x11
    COMMAND = 0x12


class Mode(IntEnum):
    """Controller mode of the robot."""

    DISARMED = 0
    CALIBRATING = 1
    READY = 2
    ARMED = 3
    FAULT = 4


class Fault(IntEnum):
    """Why the robot is in FAULT (latched until DISARM)."""

    NONE = 0
    TILT = 1
    IMU_TIMEOUT = 2
    IMU_WHOAMI = 3
    OVERRUN = 4
    ENCODER = 5
    WATCHDOG = 6
    RUNAWAY = 7
    """A wheel beyond ``wheel_speed_max_mps`` for ``runaway_ms`` while ARMED."""


class Command(IntEnum):
    """Commands the station sends in COMMAND."""

    ARM = 1
    DISARM = 2
    CALIBRATE = 3
    RESET_J = 4
    SAVE_PARAMS = 5
    REBOOT = 6
    PING = 7
    NUDGE = 8
    MOTOR_TEST_LEFT = 9
    """Bring-up: drive the left motor alone at duty ``arg`` (see ``MOTOR_TEST_DUTY_MAX``)."""
    MOTOR_TEST_RIGHT = 10
    """Bring-up: drive the right motor alone at duty ``arg``."""


class CommandStatus(IntEnum):
    """Result of a COMMAND, in COMMAND_ACK."""

    OK = 0
    REFUSED_MODE = 1
    REFUSED_TILT = 2
    REFUSED_FAULT = 3
    UNKNOWN_COMMAND = 4
    EEPROM_ERROR = 5
    INVALID_ARG = 6
    REFUSED_WIRING = 7
    """ARM while ``wiring_confirmed`` is 0 (see ``ARM_ARG_UNCONFIRMED_WIRING``)."""


MOTOR_TEST_DUTY_MAX: Final = 0.5
"""Largest ``|arg|`` of MOTOR_TEST_LEFT/RIGHT: a duty fraction (+ forward as the wiring stands).

A motor test drives one motor with the robot READY or DISARMED (never ARMED,
CALIBRATING or in FAULT) for ``MOTOR_TEST_HOLD_MS`` after the last such command: the
station repeats it while the test runs, so a station that goes away stops the wheel.
Any other command (DISARM first) stops it at once.
"""

MOTOR_TEST_HOLD_MS: Final = 250
"""How long one MOTOR_TEST command keeps its motor running (ms)."""


NUDGE_MAX_M: Final = 0.10
"""Largest ``|arg|`` (m) of one NUDGE; beyond it, or not finite, the robot answers INVALID_ARG.

A nudge is a step of the position setpoint, which the position-hold law answers
at once with ``k_x * arg`` of force: the bound keeps one step small. Farther moves
are several nudges (each adds to the setpoint).
"""


ARM_ARG_UNCONFIRMED_WIRING: Final = 1.0
"""ARM's ``arg`` that arms although ``wiring_confirmed`` is 0: the expert override.

Any other ``arg`` (the station sends 0) leaves such an ARM refused with REFUSED_WIRING.
"""


class WiringFlag(IntEnum):
    """Bits of the ``wiring_reversed`` parameter: what the firmware turns round.

    A reversed motor has its leads swapped (IN1=1 IN2=0 drives it backward): the
    firmware negates that wheel's duty. A reversed encoder counts down when its
    wheel rolls forward: the firmware negates that count where it enters.
    """

    MOTOR_LEFT = 1
    MOTOR_RIGHT = 2
    ENCODER_LEFT = 4
    ENCODER_RIGHT = 8


class ParamStatus(IntEnum):
    """Result of a PARAM_SET, in PARAM_ACK (PENDING and UNSTABLE are station-side only)."""

    OK = 0
    NOT_FINITE = 1
    OUT_OF_BOUNDS = 2
    BAD_LENGTH = 3
    REFUSED_MODE = 4
    PENDING = 5
    UNSTABLE = 6


class ParamSource(IntEnum):
    """Where the parameters the robot booted with came from (in HELLO)."""

    DEFAULTS = 0
    EEPROM = 1
    EEPROM_CORRUPT_DEFAULTS = 2
    EEPROM_OLD_DEFAULTS = 3
    """An intact image of an older parameter layout (fewer fields): defaults; SAVE_PARAMS again."""


class ResetCause(IntEnum):
    """Why the MCU last reset (in HELLO)."""

    POWER_ON = 0
    EXTERNAL = 1
    BROWN_OUT = 2
    WATCHDOG = 3
    SOFTWARE = 4
    UNKNOWN = 5


class EventCode(IntEnum):
    """What an EVENT reports; ``arg``/``value`` carry the detail named in the doc."""

    BOOT = 1
    MODE_CHANGE = 2
    FAULT = 3
    PARAMS_APPLIED = 4
    PARAMS_REJECTED = 5
    EEPROM_SAVED = 6
    EEPROM_DEFAULTS = 7
    TX_OVERFLOW = 8
    CALIBRATION_DONE = 9
    ENCODER_FALLBACK = 10


class EventLevel(IntEnum):
    """Severity of an EVENT; the values match foxglove.Log levels."""

    DEBUG = 1
    INFO = 2
    WARNING = 3
    ERROR = 4


MODE_NAMES: Final[dict[Mode, str]] = {
    Mode.DISARMED: "disarmed",
    Mode.CALIBRATING: "calibrating",
    Mode.READY: "ready",
    Mode.ARMED: "armed",
    Mode.FAULT: "fault",
}
"""The strings MCAP messages use for each mode."""

WireType = Literal["u8", "i8", "u16", "i16", "u32", "i32", "f32", "char24", "params"]
"""Wire type of a field. ``char24``: NUL-padded ASCII; ``params``: the PARAMS block."""

Direction = Literal["robot", "station"]
"""Who sends a message: ``robot`` (to the station) or ``station`` (to the robot)."""

WIRE_FORMATS: Final[dict[WireType, str]] = {
    "u8": "B",
    "i8": "b",
    "u16": "H",
    "i16": "h",
    "u32": "I",
    "i32": "i",
    "f32": "f",
    "char24": f"{TEXT_SIZE}s",
}
"""``struct`` format of each scalar wire type (all little-endian, packed)."""

WIRE_SIZES: Final[dict[WireType, int]] = {
    "u8": 1,
    "i8": 1,
    "u16": 2,
    "i16": 2,
    "u32": 4,
    "i32": 4,
    "f32": 4,
    "char24": TEXT_SIZE,
}
"""Bytes of each scalar wire type (``params`` is ``PARAMS_SIZE``)."""


@dataclass(frozen=True)
class Field:
    """One field of a message payload.

    Parameters
    ----------
    name : str
        Field name, the same in Python (Struct attribute) and C (struct member).
    wire_type : WireType
        Encoding on the wire.
    unit : str
        Physical unit or ``-``/enum name.
    doc : str
        One line for SPEC.md and the C header.

    """

    name: str
    wire_type: WireType
    unit: str
    doc: str


@dataclass(frozen=True)
class ParamField:
    """One field of the PARAMS block, with its default and inclusive bounds.

    Parameters
    ----------
    name : str
        Field name (Python attribute, C member, suffix of the C macros).
    wire_type : {"f32", "u16"}
        Encoding on the wire.
    unit : str
        Physical unit.
    default : float
        Value the firmware uses without (valid) EEPROM contents.
    min, max : float
        Inclusive bounds; the firmware rejects a PARAM_SET outside them.
    doc : str
        One line for SPEC.md and the C header.

    """

    name: str
    wire_type: Literal["f32", "u16"]
    unit: str
    default: float
    min: float
    max: float
    doc: str


@dataclass(frozen=True)
class MessageSpec:
    """One message: id, sender and payload fields in wire order.

    Parameters
    ----------
    msg_id : MsgId
        Header byte 1.
    name : str
        Upper-case name (``TELEMETRY``); the C names derive from it.
    struct_name : str
        Name of the ``protocol.messages`` Struct.
    direction : Direction
        Sender.
    fields : tuple of Field
        Payload fields in wire order.
    doc : str
        When it is sent and what it means.

    """

    msg_id: MsgId
    name: str
    struct_name: str
    direction: Direction
    fields: tuple[Field, ...]
    doc: str


PARAM_FIELDS: Final[tuple[ParamField, ...]] = (
    ParamField("k_x", "f32", "N/m", 0.0, -500.0, 500.0, "state-feedback gain on x (cart position)"),
    ParamField("k_xdot", "f32", "N s/m", 0.0, -500.0, 500.0, "state-feedback gain on x_dot"),
    ParamField("k_phi", "f32", "N/rad", 29.6942, 0.0, 500.0, "state-feedback gain on phi (tilt)"),
    ParamField("k_phidot", "f32", "N s/rad", 4.1158, 0.0, 100.0, "state-feedback gain on phi_dot"),
    ParamField("q_x", "f32", "-", 0.0, 0.0, 1e6, "LQR state weight on x (J and design)"),
    ParamField("q_xdot", "f32", "-", 0.0, 0.0, 1e6, "LQR state weight on x_dot"),
    ParamField("q_phi", "f32", "-", 1650.0, 0.0, 1e6, "LQR state weight on phi (paper's Q11)"),
    ParamField("q_phidot", "f32", "-", 25.0, 0.0, 1e6, "LQR state weight on phi_dot (Q22)"),
    ParamField("r", "f32", "-", 3.0, 1e-4, 1e6, "LQR input weight R"),
    ParamField("kf_q_angle", "f32", "deg^2/s", 0.001, 1e-6, 100.0, "Kalman process noise, angle"),
    ParamField("kf_q_bias", "f32", "(deg/s)^2/s", 0.003, 1e-6, 100.0, "Kalman process noise, bias"),
    ParamField("kf_r", "f32", "deg^2", 1.0, 1e-4, 1e4, "Kalman measurement noise (acc angle)"),
    ParamField("u_max", "f32", "N", 10.0, 0.1, 100.0, "u at full PWM duty (saturation)"),
    ParamField("arm_window_deg", "f32", "deg", 10.0, 1.0, 30.0, "ARM only for |phi| <= this"),
    ParamField("tilt_cutoff_deg", "f32", "deg", 45.0, 10.0, 80.0, "|phi| beyond -> FAULT TILT"),
    ParamField("wheel_radius_m", "f32", "m", 0.0325, 0.005, 0.5, "wheel radius (encoder -> x)"),
    ParamField("loop_hz", "u16", "Hz", 500, 100, 1000, "control loop rate; refused while ARMED"),
    ParamField("enc_cpr", "u16", "counts/rev", 1496, 1, 60000, "encoder counts per wheel rev (x4)"),
    ParamField("motor_r_ohm", "f32", "ohm", 4.0, 0.1, 100.0, "motor armature resistance R_a"),
    ParamField(
        "motor_kt_nm_per_a", "f32", "N m/A", 0.0107, 1e-4, 1.0, "motor torque constant k_t (= k_e)"
    ),
    ParamField(
        "gear_ratio", "f32", "-", 34.0, 1.0, 1000.0, "gearbox G: motor turns per wheel turn"
    ),
    ParamField("gear_eff", "f32", "-", 0.75, 0.1, 1.0, "gearbox efficiency eta"),
    ParamField(
        "motor_friction_nm", "f32", "N m", 0.0018, 0.0, 0.5, "Coulomb friction at the motor shaft"
    ),
    ParamField("batt_v", "f32", "V", 11.1, 3.0, 30.0, "battery voltage when no divider is wired"),
    ParamField(
        "batt_divider", "f32", "-", 4.0, 0.0, 20.0, "V_batt / V_pin on ADC1 (A1); 0 = none wired"
    ),
    ParamField("drive_drop_v", "f32", "V", 1.8, 0.0, 5.0, "H-bridge (L298) voltage drop"),
    ParamField(
        "drive_mode", "u16", "-", 1, 0, 1, "1: DC-motor drive; 0: duty = u / u_max (force source)"
    ),
    ParamField(
        "imu_mount",
        "u16",
        "-",
        0,
        0,
        len(MOUNTS) - 1,
        "how the MPU6050 sits on the robot: a protocol/imu_mount.py code (0: standard)",
    ),
    ParamField(
        "wiring_reversed",
        "u16",
        "WiringFlag",
        0,
        0,
        sum(WiringFlag),
        "reversed motor leads and encoders (WiringFlag bits)",
    ),
    ParamField(
        "wiring_confirmed",
        "u16",
        "-",
        1,
        0,
        1,
        "1: the wiring above is this robot's; 0: ARM refused (a robot boots 0 without an image)",
    ),
    ParamField(
        "wheel_speed_max_mps",
        "f32",
        "m/s",
        2.5,
        0.1,
        20.0,
        "runaway guard: a wheel faster than this for runaway_ms while ARMED -> FAULT RUNAWAY",
    ),
    ParamField(
        "excite_amp_n",
        "f32",
        "N",
        0.0,
        0.0,
        3.0,
        "identification: a PRBS of +-this added to u while ARMED (0: off)",
    ),
    ParamField("runaway_ms", "u16", "ms", 500, 10, 10000, "how long the runaway guard waits"),
    ParamField("excite_bit_ms", "u16", "ms", 20, 2, 1000, "identification: PRBS bit period"),
    ParamField(
        "excite_seed", "u16", "-", 1, 1, 65535, "identification: PRBS start state (restarts at ARM)"
    ),
)
"""The PARAMS block in wire order (used by PARAM_SET, PARAM_ACK and the parameter hash).

Ordered so that every f32 sits at a multiple of 4 (the generated C struct then has no
padding before its last field, and a packed block is laid out as the struct on the host).

The field index in PARAM_ACK is the 0-based position in this tuple.
"""

PARAMS_SIZE: Final = sum(WIRE_SIZES[p.wire_type] for p in PARAM_FIELDS)
"""Bytes of the packed PARAMS block (122)."""

_PARAMS = Field("params", "params", "PARAMS", "the PARAMS block (see PARAM_FIELDS)")

MESSAGES: Final[tuple[MessageSpec, ...]] = (
    MessageSpec(
        MsgId.HELLO,
        "HELLO",
        "Hello",
        "robot",
        (
            Field("proto_version", "u8", "-", "PROTOCOL_VERSION the firmware was built with"),
            Field("fw_major", "u8", "-", "firmware version, major"),
            Field("fw_minor", "u8", "-", "firmware version, minor"),
            Field("fw_patch", "u8", "-", "firmware version, patch"),
            Field("spec_hash", "u32", "-", "SPEC_HASH the firmware was built with"),
            Field("param_hash", "u32", "-", "FNV-1a of the applied PARAMS block"),
            Field("loop_hz", "u16", "Hz", "control loop rate in force"),
            Field("uptime_ms", "u32", "ms", "time since reset (wraps after 49.7 days)"),
            Field("param_source", "u8", "ParamSource", "where the boot parameters came from"),
            Field("reset_cause", "u8", "ResetCause", "why the MCU last reset"),
            Field("mode", "u8", "Mode", "controller mode"),
            Field("fault", "u8", "Fault", "latched fault (NONE unless mode is FAULT)"),
        ),
        "At boot and every 1 s as a heartbeat.",
    ),
    MessageSpec(
        MsgId.TELEMETRY,
        "TELEMETRY",
        "Telemetry",
        "robot",
        (
            Field("t_us", "u32", "us", "MCU clock (wraps after 71.6 min)"),
            Field("ax", "i16", "counts", "raw MPU6050 accelerometer X (chip axes)"),
            Field("ay", "i16", "counts", "raw MPU6050 accelerometer Y (chip axes)"),
            Field("az", "i16", "counts", "raw MPU6050 accelerometer Z (chip axes)"),
            Field("gx", "i16", "counts", "raw MPU6050 gyro X (chip axes)"),
            Field("gy", "i16", "counts", "raw MPU6050 gyro Y (chip axes)"),
            Field("gz", "i16", "counts", "raw MPU6050 gyro Z (chip axes)"),
            Field("acc_angle_deg", "f32", "deg", "tilt from the accelerometer"),
            Field("gyro_rate_dps", "f32", "deg/s", "tilt rate from the gyro"),
            Field("kf_angle_deg", "f32", "deg", "Kalman tilt estimate"),
            Field("kf_bias_dps", "f32", "deg/s", "Kalman gyro bias estimate"),
            Field(
                "enc_left", "i32", "counts", "left wheel encoder (x4), + forward (wiring applied)"
            ),
            Field("enc_right", "i32", "counts", "right wheel encoder (x4), + forward"),
            Field("u", "f32", "N", "force asked for: the law's u + the excitation, unsaturated"),
            Field("J", "f32", "-", "accumulated LQR cost since ARM/RESET_J"),
            Field("mode", "u8", "Mode", "controller mode"),
            Field("fault", "u8", "Fault", "latched fault"),
            Field("loop_us", "u16", "us", "CPU time this loop iteration used"),
            Field("overruns", "u16", "-", "loop overruns since reset (total, wraps)"),
            Field("tx_dropped", "u16", "-", "frames dropped on a full TX buffer (total, wraps)"),
            Field(
                "drive_sat", "u16", "-", "iterations the duty was clipped to +-1 since ARM (wraps)"
            ),
            Field(
                "batt_mv", "u16", "mV", "battery voltage the drive uses (filtered ADC1 or batt_v)"
            ),
            Field(
                "duty_left", "i16", "1/255", "left wheel's signed duty (+ forward; wiring applied)"
            ),
            Field("duty_right", "i16", "1/255", "signed duty applied to the right motor"),
        ),
        "Once per control loop.",
    ),
    MessageSpec(
        MsgId.PARAM_ACK,
        "PARAM_ACK",
        "ParamAck",
        "robot",
        (
            Field("request_id", "u16", "-", "request_id of the PARAM_SET/PARAM_GET answered"),
            Field("status", "u8", "ParamStatus", "OK or why the set was rejected"),
            Field("field", "u8", "-", "index of the first failing PARAMS field, 0xFF if none"),
            _PARAMS,
            Field("param_hash", "u32", "-", "FNV-1a of the PARAMS block now applied"),
        ),
        "Answer to PARAM_SET/PARAM_GET; params are the values now applied "
        "(on reject, the unchanged current ones).",
    ),
    MessageSpec(
        MsgId.COMMAND_ACK,
        "COMMAND_ACK",
        "CommandAck",
        "robot",
        (
            Field("request_id", "u16", "-", "request_id of the COMMAND answered"),
            Field("command", "u8", "Command", "the command answered"),
            Field("status", "u8", "CommandStatus", "OK or why it was refused"),
            Field("mode", "u8", "Mode", "controller mode after the command"),
        ),
        "Answer to COMMAND.",
    ),
    MessageSpec(
        MsgId.EVENT,
        "EVENT",
        "Event",
        "robot",
        (
            Field("code", "u8", "EventCode", "what happened"),
            Field("level", "u8", "EventLevel", "severity"),
            Field("arg", "i32", "-", "integer detail (see EventCode)"),
            Field("value", "f32", "-", "numeric detail (see EventCode)"),
            Field("text", "char24", "ASCII", "short text, NUL-padded"),
        ),
        "Log line / state change from the robot.",
    ),
    MessageSpec(
        MsgId.PARAM_SET,
        "PARAM_SET",
        "ParamSet",
        "station",
        (
            Field("request_id", "u16", "-", "echoed in PARAM_ACK"),
            _PARAMS,
        ),
        "The whole parameter set in one frame; answered by PARAM_ACK.",
    ),
    MessageSpec(
        MsgId.PARAM_GET,
        "PARAM_GET",
        "ParamGet",
        "station",
        (Field("request_id", "u16", "-", "echoed in PARAM_ACK"),),
        "Asks for the current parameters; answered by PARAM_ACK with status OK.",
    ),
    MessageSpec(
        MsgId.COMMAND,
        "COMMAND",
        "CommandMsg",
        "station",
        (
            Field("request_id", "u16", "-", "echoed in COMMAND_ACK"),
            Field("command", "u8", "Command", "what to do"),
            Field(
                "arg",
                "f32",
                "-",
                "NUDGE: setpoint shift in m; ARM: 1 overrides unconfirmed wiring; "
                "MOTOR_TEST_*: duty fraction; else 0",
            ),
        ),
        "A command; answered by COMMAND_ACK.",
    ),
)
"""Every message, in id order."""

MESSAGES_BY_ID: Final[dict[int, MessageSpec]] = {m.msg_id: m for m in MESSAGES}
"""``MESSAGES`` keyed by ``msg_id``."""


def payload_size(message: MessageSpec) -> int:
    """Bytes of a message's payload.

    Parameters
    ----------
    message : MessageSpec
        The message.

    Returns
    -------
    int
        Sum of the wire sizes of its fields.

    """
    return sum(
        PARAMS_SIZE if f.wire_type == "params" else WIRE_SIZES[f.wire_type] for f in message.fields
    )


_ENUMS: Final[tuple[type[IntEnum], ...]] = (
    MsgId,
    Mode,
    Fault,
    Command,
    CommandStatus,
    ParamStatus,
    ParamSource,
    ResetCause,
    EventCode,
    EventLevel,
    WiringFlag,
)


def canonical_json() -> str:
    """The canonical JSON text that ``SPEC_HASH`` hashes.

    It holds what decides compatibility on the wire: version, framing sizes,
    enum values, command bounds (``NUDGE_MAX_M``), message ids, names, field
    names and types, parameter names, types and bounds. Docs, units and
    defaults are left out, so editing them does not change the hash.

    Returns
    -------
    str
        Compact JSON with sorted keys.

    """
    spec = {
        "version": PROTOCOL_VERSION,
        "framing": {"header": HEADER_SIZE, "crc": CRC_SIZE, "body_max": BODY_MAX},
        "commands": {
            "nudge_max_m": NUDGE_MAX_M,
            "arm_arg_unconfirmed_wiring": ARM_ARG_UNCONFIRMED_WIRING,
            "motor_test_duty_max": MOTOR_TEST_DUTY_MAX,
            "motor_test_hold_ms": MOTOR_TEST_HOLD_MS,
        },
        "imu_mounts": [[m.code, m.forward, m.left, m.up] for m in MOUNTS],
        "enums": {e.__name__: {m.name: int(m.value) for m in e} for e in _ENUMS},
        "params": [[p.name, p.wire_type, p.min, p.max] for p in PARAM_FIELDS],
        "messages": [
            {
                "id": int(m.msg_id),
                "name": m.name,
                "fields": [[f.name, f.wire_type] for f in m.fields],
            }
            for m in MESSAGES
        ],
    }
    return json.dumps(spec, sort_keys=True, separators=(",", ":"))


def _spec_hash() -> int:
    digest = hashlib.sha256(canonical_json().encode("ascii")).digest()
    value: int = struct.unpack("<I", digest[:4])[0]
    return value


SPEC_HASH: Final = _spec_hash()
"""u32: first 4 bytes (little-endian) of sha256(canonical_json())."""


def _check() -> None:
    # Fail at import, not on the wire, when an edit breaks an invariant.
    for m in MESSAGES:
        if HEADER_SIZE + payload_size(m) > BODY_MAX:
            raise AssertionError(f"{m.name} does not fit in BODY_MAX")
    if len(MESSAGES_BY_ID) != len(MESSAGES) or set(MESSAGES_BY_ID) != set(MsgId):
        raise AssertionError("every MsgId needs exactly one MessageSpec")


_check()
