"""``export`` of a recording without a footer: its note says what is missing, never ``None``."""

from __future__ import annotations

import struct
import subprocess
import sys
from pathlib import Path

from groundstation.record import open_recording
from groundstation.record.synthetic import SyntheticSession

from .helpers import ROOT, record_synthetic

# The MCAP footer: opcode (1) + length (8) + summary_start, summary_offset_start (8 + 8)
# + summary_crc (4), then the closing magic (8).
_FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
_MAGIC_BYTES = 8


def _cut_at_summary(good: Path, out: Path) -> Path:
    """``good`` without its summary and footer: every record whole, the file just ends."""
    data = good.read_bytes()
    footer = data[-(_MAGIC_BYTES + _FOOTER_BYTES) : -_MAGIC_BYTES]
    (summary_start,) = struct.unpack_from("<Q", footer, 9)
    assert 0 < summary_start < len(data)
    out.write_bytes(data[:summary_start])
    return out


def test_export_of_a_file_without_footer_names_what_is_missing(tmp_path: Path) -> None:
    good = tmp_path / "good.mcap"
    record_synthetic(good, SyntheticSession(duration_s=2.0))
    cut = _cut_at_summary(good, tmp_path / "cut.mcap")
    with open_recording(cut) as recording:
        notes = list(recording.notes)
        readable = recording.message_count
    with open_recording(good) as full:
        assert readable == full.message_count  # nothing but the summary is missing
    unfinished = [n for n in notes if n.startswith("unfinished recording")]
    assert len(unfinished) == 1
    assert "None" not in unfinished[0]
    assert f"bytes; run `groundstation salvage {cut}`" in unfinished[0]

    result = subprocess.run(
        [sys.executable, "-m", "groundstation", "export", str(cut), "--csv", str(tmp_path / "csv")],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=ROOT,
    )
    assert result.returncode == 0, result.stderr
    note_lines = [line for line in result.stderr.splitlines() if line.startswith("note: ")]
    # Each note on one line (not wrapped at the console's width), none with a literal None.
    assert note_lines == [f"note: {n}" for n in notes]
    assert "None" not in result.stderr
    assert (tmp_path / "csv" / "telemetry.csv").exists()
