"""Helpers of the protocol tests: golden vectors, ctypes views of the C decoder."""

from __future__ import annotations

import ctypes
import json
from typing import Any

from protocol import spec
from protocol.codegen import VECTORS_DIR


def load_vectors() -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for path in sorted(VECTORS_DIR.glob("*.json")):
        out.extend(json.loads(path.read_text(encoding="utf-8")).get("vectors", []))
    return out


def load_invalid() -> list[dict[str, Any]]:
    out: list[dict[str, Any]] = []
    for path in sorted(VECTORS_DIR.glob("*.json")):
        out.extend(json.loads(path.read_text(encoding="utf-8")).get("invalid", []))
    return out


class CDecoder(ctypes.Structure):
    """``proto_decoder_t`` (layout of protocol/c/proto_frame.h)."""

    _fields_ = [
        ("buf", ctypes.c_uint8 * spec.ENCODED_MAX),
        ("len", ctypes.c_uint8),
        ("flags", ctypes.c_uint8),
        ("frames", ctypes.c_uint16),
        ("crc_errors", ctypes.c_uint16),
        ("framing_errors", ctypes.c_uint16),
        ("version_errors", ctypes.c_uint16),
        ("unknown_ids", ctypes.c_uint16),
    ]


class CFrame(ctypes.Structure):
    """``proto_frame_t``."""

    _fields_ = [
        ("msg_id", ctypes.c_uint8),
        ("seq", ctypes.c_uint16),
        ("len", ctypes.c_uint8),
        ("payload", ctypes.POINTER(ctypes.c_uint8)),
    ]


# proto_feed_status_t values, in declaration order.
FEED_STATUS = [
    "NEED_MORE",
    "FRAME",
    "ERR_CRC",
    "ERR_COBS",
    "ERR_LENGTH",
    "ERR_OVERFLOW",
    "ERR_VERSION",
    "ERR_UNKNOWN_ID",
]


def c_decode_stream(
    lib: ctypes.CDLL, data: bytes
) -> tuple[list[tuple[int, int, bytes]], dict[str, int], list[str]]:
    """Feed ``data`` byte by byte to the C decoder: frames, counters and non-idle statuses."""
    dec = CDecoder()
    frame = CFrame()
    lib.proto_decoder_init(ctypes.byref(dec))
    frames: list[tuple[int, int, bytes]] = []
    statuses: list[str] = []
    for byte in data:
        st = FEED_STATUS[lib.proto_decoder_feed(ctypes.byref(dec), byte, ctypes.byref(frame))]
        if st == "FRAME":
            frames.append((frame.msg_id, frame.seq, ctypes.string_at(frame.payload, frame.len)))
        if st != "NEED_MORE":
            statuses.append(st)
    counters = {
        name: getattr(dec, name)
        for name in ("frames", "crc_errors", "framing_errors", "version_errors", "unknown_ids")
    }
    return frames, counters, statuses
