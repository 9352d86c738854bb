"""The C side: host tests with sanitizers, the AVR compile check, and the fuzzer."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess

import pytest

from protocol.codegen import C_DIR
from protocol.frame import crc16
from protocol.messages import Params, pack_params, params_hash


def run_make(*targets: str, **env: str) -> subprocess.CompletedProcess[str]:
    for tool in ("make", "gcc", "avr-gcc"):
        assert shutil.which(tool), f"{tool} is required (installed by .ci/setup)"
    args = ["make", "-s", "-C", str(C_DIR), *targets, *(f"{k}={v}" for k, v in env.items())]
    return subprocess.run(args, capture_output=True, text=True, check=False, timeout=600)


def test_c_host_tests_pass_under_sanitizers() -> None:
    proc = run_make("test")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    m = re.search(r"(\d+) checks, (\d+) failures \((\d+) vectors", proc.stdout)
    assert m is not None, proc.stdout
    assert int(m.group(1)) > 1000 and m.group(2) == "0" and int(m.group(3)) >= 8


def test_avr_build_fits_a_small_budget() -> None:
    proc = run_make("avr-check")
    assert proc.returncode == 0, proc.stdout + proc.stderr
    pattern = r"^\s*(\d+)\s+\d+\s+\d+\s+\d+\s+\w+\s+\S*?(proto_\w+)\.avr\.o$"
    sizes = {name: int(text) for text, name in re.findall(pattern, proc.stdout, re.M)}
    assert 0 < sizes["proto_frame"] < 2048, proc.stdout  # flash bytes: framing + decoder
    assert 0 < sizes["proto_gen"] < 8192, proc.stdout  # all pack/unpack (gc-sections trims)


def test_c_and_python_agree_on_crc_and_params_hash(clib: ctypes.CDLL) -> None:
    for data in (b"", b"123456789", bytes(range(256))):
        assert clib.proto_crc16(data, len(data)) == crc16(data)
    # proto_params_t on the host is 16 floats + 2 u16: pack it as the C struct.
    p = Params.defaults()
    raw = pack_params(p)  # same field order; on x86-64 the struct has no padding here
    assert clib.proto_params_hash(raw) == params_hash(p)


@pytest.mark.slow
def test_fuzz_the_decoder_with_libfuzzer() -> None:
    assert shutil.which("clang"), "clang is required (installed by .ci/setup)"
    proc = run_make("fuzz", FUZZ_ARGS="-runs=200000 -seed=1 -print_final_stats=1")
    out = proc.stdout + proc.stderr
    assert proc.returncode == 0, out[-4000:]
    assert re.search(r"Done 200000 runs", out), out[-2000:]
    assert "ERROR: AddressSanitizer" not in out and "runtime error" not in out
