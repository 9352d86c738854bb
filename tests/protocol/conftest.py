"""Fixtures: the C protocol code built as a shared library for ctypes."""

from __future__ import annotations

import ctypes
import shutil
import subprocess

import pytest

from protocol.codegen import C_DIR
from tests.protocol.helpers import CDecoder, CFrame


@pytest.fixture(scope="session")
def clib(tmp_path_factory: pytest.TempPathFactory) -> ctypes.CDLL:
    """proto_frame.c + proto_gen.c compiled into a shared library for ctypes."""
    gcc = shutil.which("gcc")
    assert gcc is not None, "gcc is required (installed by .ci/setup)"
    out = tmp_path_factory.mktemp("clib") / "libproto.so"
    subprocess.run(
        [
            gcc,
            "-std=c99",
            "-O1",
            "-Wall",
            "-Wextra",
            "-Werror",
            "-shared",
            "-fPIC",
            "-o",
            str(out),
            str(C_DIR / "proto_frame.c"),
            str(C_DIR / "proto_gen.c"),
        ],
        check=True,
    )
    lib = ctypes.CDLL(str(out))
    lib.proto_decoder_init.argtypes = [ctypes.POINTER(CDecoder)]
    lib.proto_decoder_init.restype = None
    lib.proto_decoder_feed.argtypes = [
        ctypes.POINTER(CDecoder),
        ctypes.c_uint8,
        ctypes.POINTER(CFrame),
    ]
    lib.proto_decoder_feed.restype = ctypes.c_int
    lib.proto_frame_encode.argtypes = [
        ctypes.c_uint8,
        ctypes.c_uint16,
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_char_p,
        ctypes.c_size_t,
    ]
    lib.proto_frame_encode.restype = ctypes.c_size_t
    lib.proto_crc16.argtypes = [ctypes.c_char_p, ctypes.c_size_t]
    lib.proto_crc16.restype = ctypes.c_uint16
    lib.proto_params_hash.argtypes = [ctypes.c_char_p]
    lib.proto_params_hash.restype = ctypes.c_uint32
    return lib
