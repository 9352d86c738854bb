"""Write the golden vectors ``protocol/vectors/*.json``.

Run by hand: ``python -m tests.protocol.make_vectors``.

The vectors are golden: once written they are the reference that the Python
codec, an independent reference implementation in the tests, and the C code
must all reproduce. Re-running this script must not change them (a test
checks that), so a codec change that alters the wire shows up as a diff.
"""

from __future__ import annotations

import json
import struct
import sys
from pathlib import Path
from typing import Any

import msgspec

from protocol import codec, spec
from protocol.messages import (
    CommandAck,
    CommandMsg,
    Event,
    Hello,
    Message,
    ParamAck,
    ParamGet,
    Params,
    ParamSet,
    Telemetry,
    params_hash,
)
from protocol.spec import Command, CommandStatus, EventCode, EventLevel, Fault, Mode, MsgId

VECTORS_DIR = Path(__file__).resolve().parents[2] / "protocol" / "vectors"

FLT_MAX = struct.unpack("<f", struct.pack("<I", 0x7F7FFFFF))[0]
FLT_MIN_NORMAL = struct.unpack("<f", struct.pack("<I", 0x00800000))[0]


def _bound_params(which: str) -> Params:
    values = [getattr(p, which) for p in spec.PARAM_FIELDS]
    values = [
        struct.unpack("<f", struct.pack("<f", v))[0] if p.wire_type == "f32" else int(v)
        for p, v in zip(spec.PARAM_FIELDS, values, strict=True)
    ]
    return Params(*values)


def cases() -> dict[str, list[tuple[str, int, Message]]]:
    """Vectors per file: (name, seq, message)."""
    d = Params.defaults()
    lo = _bound_params("min")
    hi = _bound_params("max")
    return {
        "hello": [
            (
                "hello_boot",
                0,
                Hello(1, 0, 1, 0, spec.SPEC_HASH, params_hash(d), 500, 12, 1, 0, 0, 0),
            ),
            (
                "hello_max",
                65535,
                Hello(255, 255, 255, 255, 0xFFFFFFFF, 0xFFFFFFFF, 65535, 0xFFFFFFFF, 2, 5, 4, 6),
            ),
        ],
        "telemetry": [
            (
                "telemetry_typical",
                1234,
                Telemetry(
                    t_us=3_000_000,
                    ax=-412,
                    ay=37,
                    az=16210,
                    gx=-131,
                    gy=262,
                    gz=-5,
                    acc_angle_deg=-1.25,
                    gyro_rate_dps=2.5,
                    kf_angle_deg=-1.1875,
                    kf_bias_dps=0.03125,
                    enc_left=-1496,
                    enc_right=1500,
                    u=-0.75,
                    J=12.5,
                    mode=Mode.ARMED,
                    fault=Fault.NONE,
                    loop_us=812,
                    overruns=0,
                    tx_dropped=3,
                    drive_sat=17,
                    batt_mv=11_840,
                    duty_left=-131,
                    duty_right=-129,
                ),
            ),
            (
                "telemetry_min",
                65535,
                Telemetry(
                    0,
                    -32768,
                    -32768,
                    -32768,
                    -32768,
                    -32768,
                    -32768,
                    -FLT_MAX,
                    -FLT_MAX,
                    -FLT_MIN_NORMAL,
                    -1.0,
                    -2147483648,
                    -2147483648,
                    -FLT_MAX,
                    0.0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    -32768,
                    -32768,
                ),
            ),
            (
                "telemetry_max",
                0,
                Telemetry(
                    0xFFFFFFFF,
                    32767,
                    32767,
                    32767,
                    32767,
                    32767,
                    32767,
                    FLT_MAX,
                    FLT_MAX,
                    FLT_MIN_NORMAL,
                    1.0,
                    2147483647,
                    2147483647,
                    FLT_MAX,
                    FLT_MAX,
                    4,
                    6,
                    65535,
                    65535,
                    65535,
                    65535,
                    65535,
                    32767,
                    32767,
                ),
            ),
            (
                "telemetry_zero",
                1,
                Telemetry(
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0.0,
                    0.0,
                    0.0,
                    0.0,
                    0,
                    0,
                    0.0,
                    0.0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                    0,
                ),
            ),
        ],
        "param_ack": [
            ("param_ack_ok_defaults", 7, ParamAck(1, 0, 0xFF, d, params_hash(d))),
            ("param_ack_rejected_min", 8, ParamAck(65535, 2, 17, lo, params_hash(lo))),
            ("param_ack_max", 9, ParamAck(0, 4, 16, hi, params_hash(hi))),
        ],
        "command_ack": [
            ("command_ack_arm_ok", 100, CommandAck(42, Command.ARM, CommandStatus.OK, Mode.ARMED)),
            (
                "command_ack_refused_tilt",
                101,
                CommandAck(65535, Command.ARM, CommandStatus.REFUSED_TILT, Mode.READY),
            ),
            (
                "command_ack_nudge_invalid_arg",
                102,
                CommandAck(7, Command.NUDGE, CommandStatus.INVALID_ARG, Mode.ARMED),
            ),
            (
                "command_ack_refused_wiring",
                103,
                CommandAck(8, Command.ARM, CommandStatus.REFUSED_WIRING, Mode.READY),
            ),
        ],
        "event": [
            (
                "event_fault_tilt",
                5,
                Event(EventCode.FAULT, EventLevel.ERROR, Fault.TILT, 46.5, "tilt 46.5 deg"),
            ),
            (
                "event_full_text",
                6,
                Event(EventCode.TX_OVERFLOW, EventLevel.WARNING, -2147483648, -FLT_MAX, "X" * 24),
            ),
            ("event_empty_text", 7, Event(EventCode.BOOT, EventLevel.INFO, 2147483647, 0.0, "")),
            (
                "event_fault_runaway",
                8,
                Event(EventCode.FAULT, EventLevel.ERROR, Fault.RUNAWAY, 0.0, ""),
            ),
        ],
        "param_set": [
            ("param_set_defaults", 0, ParamSet(1, d)),
            ("param_set_min", 65535, ParamSet(2, lo)),
            ("param_set_max", 1, ParamSet(65535, hi)),
        ],
        "param_get": [
            ("param_get", 2, ParamGet(3)),
            ("param_get_max", 65535, ParamGet(65535)),
        ],
        "command": [
            ("command_arm", 3, CommandMsg(4, Command.ARM, 0.0)),
            ("command_ping_arg", 0, CommandMsg(65535, Command.PING, -1.5)),
            ("command_nudge_back", 4, CommandMsg(5, Command.NUDGE, -0.0625)),  # f32-exact
            ("command_arm_unconfirmed_wiring", 5, CommandMsg(6, Command.ARM, 1.0)),
        ],
    }


def _fields(message: Message) -> dict[str, Any]:
    out: dict[str, Any] = msgspec.to_builtins(message, order="deterministic")
    names = [f for f in message.__struct_fields__]
    # array_like Structs serialise as lists: rebuild the name -> value mapping.
    fields = dict(zip(names, out, strict=True))
    if "params" in fields:
        fields["params"] = dict(zip(Params.__struct_fields__, fields["params"], strict=True))
    return fields


def _vector(name: str, seq: int, message: Message) -> dict[str, Any]:
    frame = codec.encode(message, seq)
    body = codec.decode(frame)
    assert body.message == message, name
    msg_id = codec.message_id(message)
    mspec = spec.MESSAGES_BY_ID[msg_id]
    payload = frame_payload(frame)
    v: dict[str, Any] = {
        "name": name,
        "message": mspec.name,
        "msg_id": int(msg_id),
        "seq": seq,
        "fields": _fields(message),
        "payload_hex": payload.hex(),
        "frame_hex": frame.hex(),
    }
    params = getattr(message, "params", None)
    if isinstance(params, Params):
        v["params_hash"] = params_hash(params)
    return v


def frame_payload(frame: bytes) -> bytes:
    from protocol.frame import open_frame

    body = open_frame(frame)
    return body[spec.HEADER_SIZE :]


def _filler(payload: bytes) -> bytes:
    n = spec.BODY_MAX - spec.HEADER_SIZE - len(payload) + 8
    return bytes(1 + i % 255 for i in range(n))


def invalid_vectors() -> list[dict[str, Any]]:
    """Frames every decoder must reject, with the expected error (Python class, C status)."""
    from protocol.frame import build_body, cobs_encode, crc3, crc16, seal

    good = codec.encode(ParamGet(3), 2)
    tel_payload = frame_payload(codec.encode(cases()["telemetry"][0][2], 1))

    def wire(body: bytes) -> str:
        return seal(body).hex()

    def head(version: int, msg_id: int) -> bytes:
        return struct.pack("<BBH", version, msg_id, 5)

    flipped = bytearray(good)
    flipped[3] ^= 0x10
    top_clear = bytearray(good)
    top_clear[-2] ^= 0x80  # the last crc3 byte: its fixed top bit
    # A CRC-good frame whose first COBS block claims 15 data bytes but has 5.
    truncated = bytes([0x10, 2, MsgId.PARAM_GET, 5, 1, 3])
    # The same message framed as protocol version 1 did: COBS(body | crc16 BE) 0x00.
    v1_body = head(1, MsgId.PARAM_GET) + b"\x03\x00"
    v1_frame = cobs_encode(v1_body + struct.pack(">H", crc16(v1_body))) + b"\x00"
    return [
        {
            "name": "crc_bit_flip",
            "frame_hex": bytes(flipped).hex(),
            "error": "CrcError",
            "c_status": "ERR_CRC",
        },
        {
            "name": "crc3_top_bit_clear",
            "frame_hex": bytes(top_clear).hex(),
            "error": "CrcError",
            "c_status": "ERR_CRC",
        },
        {
            "name": "truncated_cobs_block",
            "frame_hex": (truncated + crc3(crc16(truncated)) + b"\x00").hex(),
            "error": "CobsError",
            "c_status": "ERR_COBS",
        },
        {
            "name": "short_frame",
            "frame_hex": wire(bytes([spec.PROTOCOL_VERSION, MsgId.PARAM_GET, 0])),
            "error": "LengthError",
            "c_status": "ERR_LENGTH",
        },
        {
            "name": "wrong_length_for_id",
            "frame_hex": wire(head(spec.PROTOCOL_VERSION, MsgId.PARAM_GET) + b"\x03\x00\x00"),
            "error": "LengthError",
            "c_status": "ERR_LENGTH",
        },
        {
            "name": "version_1_header",
            "frame_hex": wire(head(1, MsgId.PARAM_GET) + b"\x03\x00"),
            "error": "VersionError",
            "c_status": "ERR_VERSION",
        },
        {
            # The version before the drive's parameters: its PARAMS block was 68 bytes.
            "name": "version_2_header",
            "frame_hex": wire(head(2, MsgId.PARAM_GET) + b"\x03\x00"),
            "error": "VersionError",
            "c_status": "ERR_VERSION",
        },
        {
            "name": "version_1_framing",
            "frame_hex": v1_frame.hex(),
            "error": "CrcError",
            "c_status": "ERR_CRC",
        },
        {
            "name": "unknown_id_0x7f",
            "frame_hex": wire(head(spec.PROTOCOL_VERSION, 0x7F) + b"\x03\x00"),
            "error": "UnknownMessageError",
            "c_status": "ERR_UNKNOWN_ID",
        },
        {
            "name": "oversize_body",
            # Zero-free filler: the body comes out 8 bytes over BODY_MAX (and COBS one byte).
            "frame_hex": wire(build_body(MsgId.TELEMETRY, 1, tel_payload + _filler(tel_payload))),
            "error": "CobsError",
            "c_status": "ERR_OVERFLOW",
        },
    ]


def write() -> list[Path]:
    """Write every vector file; returns the paths."""
    VECTORS_DIR.mkdir(parents=True, exist_ok=True)
    paths = []
    for stem, items in cases().items():
        doc = {
            "description": f"Golden {stem.upper()} frames: fields, payload, wire frame.",
            "protocol_version": spec.PROTOCOL_VERSION,
            "vectors": [_vector(*item) for item in items],
        }
        paths.append(_dump(VECTORS_DIR / f"{stem}.json", doc))
    doc = {
        "description": "Frames every decoder must reject: Python error class and C feed status.",
        "protocol_version": spec.PROTOCOL_VERSION,
        "invalid": invalid_vectors(),
    }
    paths.append(_dump(VECTORS_DIR / "invalid.json", doc))
    return paths


def _dump(path: Path, doc: dict[str, Any]) -> Path:
    path.write_text(json.dumps(doc, indent=2) + "\n", encoding="utf-8")
    return path


if __name__ == "__main__":
    for p in write():
        sys.stdout.write(f"{p}\n")
