"""encode/decode: round trips, golden vectors against an independent reference, errors."""

from __future__ import annotations

import struct
from typing import Any

import msgspec
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from protocol import codec, errors, messages, spec
from protocol.codec import Received, decode, encode
from protocol.frame import crc3, crc16
from protocol.messages import Event, Params, ParamSet, Telemetry
from protocol.spec import MESSAGES, MsgId
from tests.protocol import make_vectors
from tests.protocol.helpers import load_invalid, load_vectors
from tests.protocol.strategies import message_of, seqs

VECTORS = load_vectors()
INVALID = load_invalid()


# ---- an independent reference implementation (bitwise CRC, textbook COBS) -------


def ref_crc16(data: bytes) -> int:
    crc = 0xFFFF
    for byte in data:
        crc ^= byte << 8
        for _ in range(8):
            crc = ((crc << 1) ^ 0x1021) if crc & 0x8000 else crc << 1
            crc &= 0xFFFF
    return crc


def ref_cobs(data: bytes) -> bytes:
    out = bytearray()
    block = bytearray()
    for byte in data:
        if byte == 0:
            out += bytes([len(block) + 1]) + block
            block.clear()
        else:
            block.append(byte)
            if len(block) == 254:
                out += b"\xff" + block
                block.clear()
    return bytes(out + bytes([len(block) + 1]) + block)


def ref_payload(m: spec.MessageSpec, fields: dict[str, Any]) -> bytes:
    fmt = {"u8": "B", "i8": "b", "u16": "H", "i16": "h", "u32": "I", "i32": "i", "f32": "f"}
    out = b""
    for f in m.fields:
        value = fields[f.name]
        if f.wire_type == "params":
            for p in spec.PARAM_FIELDS:
                out += struct.pack("<" + fmt[p.wire_type], value[p.name])
        elif f.wire_type == "char24":
            out += value.encode("ascii").ljust(24, b"\x00")
        else:
            out += struct.pack("<" + fmt[f.wire_type], value)
    return out


def ref_frame(msg_id: int, seq: int, payload: bytes) -> bytes:
    # Protocol version 4 (version 2's framing, larger PARAMS): COBS(header | payload) | crc3 |
    # 0x00, the CRC over the encoding.
    encoded = ref_cobs(bytes([4, msg_id, seq & 0xFF, seq >> 8]) + payload)
    crc = ref_crc16(encoded)
    crc3 = bytes([0x80 | crc & 0x7F, 0x80 | (crc >> 7) & 0x7F, 0x80 | crc >> 14])
    return encoded + crc3 + b"\x00"


def test_reference_crc_matches_the_catalogue_check_value() -> None:
    assert ref_crc16(b"123456789") == 0x29B1
    from protocol.frame import crc16

    assert crc16(b"123456789") == 0x29B1


def _message(v: dict[str, Any]) -> messages.Message:
    m = spec.MESSAGES_BY_ID[v["msg_id"]]
    cls = getattr(messages, m.struct_name)
    fields = dict(v["fields"])
    if "params" in fields:
        fields["params"] = Params(**fields["params"])
    return cls(**fields)


def test_every_message_type_has_golden_vectors() -> None:
    assert {v["msg_id"] for v in VECTORS} == {int(i) for i in MsgId}
    seqs_seen = {v["seq"] for v in VECTORS}
    assert {0, 65535} <= seqs_seen


@pytest.mark.parametrize("v", VECTORS, ids=[v["name"] for v in VECTORS])
def test_golden_vector(v: dict[str, Any]) -> None:
    m = spec.MESSAGES_BY_ID[v["msg_id"]]
    message = _message(v)
    frame = bytes.fromhex(v["frame_hex"])
    payload = bytes.fromhex(v["payload_hex"])
    # The independent reference agrees with the stored bytes ...
    assert ref_payload(m, v["fields"]) == payload
    assert ref_frame(v["msg_id"], v["seq"], payload) == frame
    # ... and so does the codec, both ways.
    assert encode(message, v["seq"]) == frame
    assert decode(frame) == Received(v["seq"], message)
    assert decode(frame[:-1]) == Received(v["seq"], message)
    if "params_hash" in v:
        assert messages.params_hash(message.params) == v["params_hash"]  # type: ignore[union-attr]


def test_golden_vectors_are_reproducible() -> None:
    """Regenerating the vectors gives the stored ones (a wire change shows up as a diff)."""
    stored = {v["name"]: v for v in VECTORS}
    for items in make_vectors.cases().values():
        for name, seq, message in items:
            assert make_vectors._vector(name, seq, message) == stored[name]
    assert make_vectors.invalid_vectors() == INVALID


@pytest.mark.parametrize("v", INVALID, ids=[v["name"] for v in INVALID])
def test_invalid_vector_raises_its_error(v: dict[str, Any]) -> None:
    frame = bytes.fromhex(v["frame_hex"])
    cls = getattr(errors, v["error"])
    with pytest.raises(cls) as info:
        decode(frame)
    assert isinstance(info.value, errors.ProtocolError)
    assert isinstance(info.value, ValueError)
    assert isinstance(info.value, errors.GroundstationError)
    assert "\n" not in str(info.value) and str(info.value)


@pytest.mark.parametrize("m", MESSAGES, ids=[m.name for m in MESSAGES])
@settings(max_examples=150, deadline=None)
@given(data=st.data(), seq=seqs)
def test_round_trip(m: spec.MessageSpec, data: st.DataObject, seq: int) -> None:
    message = data.draw(message_of(m))
    frame = encode(message, seq)
    assert frame.endswith(b"\x00") and frame.count(0) == 1
    assert len(frame) == spec.HEADER_SIZE + spec.payload_size(m) + spec.CRC_SIZE + 2
    assert decode(frame) == Received(seq, message)
    assert codec.message_id(message) == m.msg_id
    # The stream decoder gives the same, fed byte by byte.
    dec = codec.StreamDecoder()
    out = [r for i in range(len(frame)) for r in dec.feed(frame[i : i + 1])]
    assert out == [Received(seq, message)]


def test_decoded_messages_are_frozen_and_typed() -> None:
    v = next(v for v in VECTORS if v["name"] == "telemetry_typical")
    r = decode(bytes.fromhex(v["frame_hex"]))
    assert isinstance(r.message, Telemetry)
    assert r.message.kf_angle_deg == -1.1875 and r.message.enc_left == -1496
    assert r.message.mode == spec.Mode.ARMED
    with pytest.raises(AttributeError):
        r.message.mode = 0  # type: ignore[misc]
    with pytest.raises(AttributeError):
        r.seq = 1  # type: ignore[misc]
    # msgspec encodes them for MCAP JSON.
    assert msgspec.json.decode(msgspec.json.encode(r.message), type=Telemetry) == r.message


def test_event_text_is_nul_padded_ascii() -> None:
    e = Event(spec.EventCode.BOOT, spec.EventLevel.INFO, 0, 0.0, "hi")
    assert decode(encode(e, 1)).message == e
    with pytest.raises(errors.EncodeError, match="at most 24"):
        encode(msgspec.structs.replace(e, text="x" * 25), 1)
    with pytest.raises(errors.EncodeError, match="not ASCII"):
        encode(msgspec.structs.replace(e, text="tilt 45°"), 1)


@pytest.mark.parametrize(
    ("message", "seq", "match"),
    [
        (messages.ParamGet(1), 65536, "seq 65536"),
        (messages.ParamGet(1), -1, "seq -1"),
        (messages.ParamGet(70000), 0, "ParamGet"),
        (messages.CommandMsg(1, 256, 0.0), 0, "CommandMsg"),
        (ParamSet(1, msgspec.structs.replace(Params.defaults(), loop_hz=-1)), 0, "ParamSet"),
        (messages.CommandAck(1, 1, 0, 1.5), 0, "CommandAck"),  # type: ignore[arg-type]
    ],
)
def test_encode_rejects_values_that_do_not_fit(
    message: messages.Message, seq: int, match: str
) -> None:
    with pytest.raises(errors.EncodeError, match=match):
        encode(message, seq)


def test_encode_rejects_a_non_message() -> None:
    with pytest.raises(errors.EncodeError, match="not a wire message"):
        encode(Params.defaults(), 0)  # type: ignore[arg-type]


_TRUNCATED = b"\x09\x02\x11\x05\x01\x03"


@pytest.mark.parametrize(
    ("frame", "cls", "match"),
    [
        (b"", errors.CobsError, "empty"),
        (b"\x00", errors.CobsError, "empty"),
        (b"\x02\x01\x00\x02\x01\x00", errors.CobsError, "0x00 inside"),
        # A good CRC over a COBS block that claims 8 data bytes and has 5.
        (_TRUNCATED + crc3(crc16(_TRUNCATED)), errors.CobsError, "bad COBS"),
        (_TRUNCATED + b"\x81\x82\x83", errors.CrcError, "CRC mismatch in a 9-byte frame"),
        # one byte longer than the longest encoded frame
        (
            b"\x01" * (spec.ENCODED_MAX + 1),
            errors.CobsError,
            f"{spec.ENCODED_MAX + 1} wire bytes",
        ),
        (b"\x03\x01\x02", errors.LengthError, "3 wire bytes"),
    ],
)
def test_decode_errors_are_one_line(frame: bytes, cls: type[Exception], match: str) -> None:
    with pytest.raises(cls, match=match):
        decode(frame)


def test_decode_names_the_message_on_a_length_error() -> None:
    from protocol.frame import build_frame

    with pytest.raises(errors.LengthError, match="TELEMETRY body is 8 bytes, expected 68"):
        decode(build_frame(MsgId.TELEMETRY, 3, b"\x00" * 4))
    with pytest.raises(errors.UnknownMessageError, match="0x42"):
        decode(build_frame(0x42, 3, b""))
