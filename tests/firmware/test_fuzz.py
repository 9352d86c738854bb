"""The robot's receive path fuzzed (libFuzzer, ASan + UBSan) from the golden station frames."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
VECTORS = ROOT / "protocol" / "vectors"


@pytest.mark.slow
def test_fuzz_whole_iterations(tmp_path: Path) -> None:
    corpus = tmp_path / "corpus"
    corpus.mkdir()
    frames = []
    for path in sorted(VECTORS.glob("*.json")):
        for v in json.loads(path.read_text()).get("vectors", []):
            if v.get("msg_id", 0) >= 0x10 and "frame_hex" in v:
                frames.append(bytes.fromhex(v["frame_hex"]))
    assert len(frames) >= 5, "golden station frames missing"
    # Seeds: each frame alone and all of them back to back, behind the control byte.
    for i, frame in enumerate(frames):
        (corpus / f"seed{i}").write_bytes(bytes([i * 7 % 256]) + frame * 3)
    (corpus / "all").write_bytes(b"\x20" + b"".join(frames))
    result = subprocess.run(
        [
            "nice",
            "make",
            "-s",
            "-C",
            str(ROOT / "firmware"),
            "fuzz",
            f"FUZZ_ARGS=-runs=6000 -max_len=1024 -seed=7 {corpus}",
        ],
        capture_output=True,
        text=True,
        check=False,
        timeout=240,
    )
    assert result.returncode == 0, result.stdout[-3000:] + result.stderr[-3000:]
    assert "Done 6000 runs" in result.stderr
