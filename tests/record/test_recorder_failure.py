"""Write errors while recording: a real full disk (tmpfs), a removed directory.

The recorder stops at the first error, says why in one line (with the
salvage command), keeps everything it flushed in a ``.part`` that salvage
turns into a valid file, and never raises into the session.
"""

from __future__ import annotations

import itertools
import logging
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest
from mcap.reader import make_reader

from groundstation.errors import RecordError
from groundstation.listener import StationEvent
from groundstation.record import Recorder, salvage
from groundstation.record.synthetic import SyntheticSession, play

from .helpers import ROOT, tmpfs


def wait_until(predicate: object, timeout_s: float) -> float:
    """Seconds until ``predicate()`` held; fails after ``timeout_s``."""
    start = time.monotonic()
    while not predicate():  # type: ignore[operator]
        assert time.monotonic() - start < timeout_s, f"not within {timeout_s} s"
        time.sleep(0.01)
    return time.monotonic() - start


def test_a_full_disk_stops_the_recording_with_its_reason_and_keeps_the_part(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.ERROR, logger="groundstation.record")
    failures: list[Recorder] = []
    with tmpfs(tmp_path / "disk", "384k") as disk:
        recorder = Recorder(disk / "full.mcap", flush_interval_s=0.2, on_failure=failures.append)
        fed_ns: list[int] = []
        for item in SyntheticSession(duration_s=40.0).items():
            play(recorder, iter([item]))  # never raises, whatever the disk does
            fed_ns.append(item.t_ns)
            if recorder.failure is not None:
                break
        failed_after_s = wait_until(lambda: failures, 2.0)
        assert failures == [recorder]
        failure = recorder.failure
        assert failure is not None
        assert "\n" not in failure
        assert "No space left on device (ENOSPC)" in failure
        assert f"salvage with: groundstation salvage {recorder.part_path}" in failure
        assert recorder.failure_reason == "No space left on device (ENOSPC)"
        assert recorder.closed
        recorder.on_event(fed_ns[-1], StationEvent("info", "ui", "late", "ignored"))
        assert recorder.close() == recorder.part_path  # the file that exists
        assert not recorder.path.exists()
        errors = [r for r in caplog.records if r.levelno >= logging.ERROR]
        assert len(errors) == 1, [r.getMessage() for r in errors]
        assert "No space left on device" in errors[0].getMessage()
        # What was flushed is salvageable, onto a disk with room.
        report = salvage(recorder.part_path, tmp_path / "saved.mcap", remove_part=False)
    assert report.output is not None
    with report.output.open("rb") as f:
        reader = make_reader(f, validate_crcs=True)
        telemetry = [m.log_time for _s, c, m in reader.iter_messages() if c.topic == "/telemetry"]
    assert len(telemetry) > 1000
    assert telemetry == sorted(telemetry)
    assert telemetry[0] == fed_ns[0] or telemetry[0] - fed_ns[0] < 10_000_000
    gaps_s = [(b - a) / 1e9 for a, b in itertools.pairwise(telemetry)]
    assert max(gaps_s) < 0.01  # no hole: every frame up to the last flushed chunk
    lost_s = (fed_ns[-1] - telemetry[-1]) / 1e9
    assert lost_s < 2.0
    print(  # noqa: T201  (the figure for the proof README)
        f"\nfull disk: failed {failed_after_s * 1000:.0f} ms after the write error was met, "
        f"{len(telemetry)} telemetry frames salvaged, the last {lost_s:.2f} s fed were lost"
    )


def test_a_full_disk_at_start_is_one_line_and_leaves_no_file(tmp_path: Path) -> None:
    with tmpfs(tmp_path / "disk", "64k") as disk:
        filler = (disk / "filler").open("wb", buffering=0)
        with filler, pytest.raises(OSError, match="No space left"):
            while True:
                filler.write(b"\0" * 4096)
        with pytest.raises(RecordError, match=r"No space left on device \(ENOSPC\)") as caught:
            Recorder(disk / "none.mcap")
        assert "\n" not in str(caught.value)
        assert sorted(p.name for p in disk.iterdir()) == ["filler"]


def test_a_removed_directory_is_a_failure_within_two_seconds(tmp_path: Path) -> None:
    folder = tmp_path / "gone"
    failures: list[Recorder] = []
    recorder = Recorder(folder / "r.mcap", flush_interval_s=0.2, on_failure=failures.append)
    recorder.on_event(1, StationEvent("info", "ui", "x", "y"))
    shutil.rmtree(folder)
    took_s = wait_until(lambda: failures, 2.0)
    assert failures == [recorder]
    assert recorder.failure is not None
    assert "deleted or its directory removed" in recorder.failure
    assert "nothing was kept" in recorder.failure
    assert recorder.close() == recorder.part_path
    assert took_s < 2.0


@pytest.mark.sim
@pytest.mark.slow
@pytest.mark.timeout(300)
def test_the_live_command_says_a_full_disk_once_in_one_line(tmp_path: Path) -> None:
    """``groundstation ui --sim --record DIR`` onto a disk that fills up: one stderr line."""
    with tmpfs(tmp_path / "disk", "256k") as disk:
        result = subprocess.run(
            [
                sys.executable,
                "-m",
                "groundstation",
                "ui",
                "--sim",
                "--http-port",
                "0",
                "--record",
                str(disk),
                "--duration",
                "25",
            ],
            capture_output=True,
            text=True,
            timeout=240,
            check=False,
            cwd=ROOT,
        )
        parts = list(disk.glob("*.mcap.part"))
        assert result.returncode == 0, result.stderr
        said = [line for line in result.stderr.splitlines() if "No space left" in line]
        assert len(parts) == 1
        assert said == [
            f"recording failed: No space left on device (ENOSPC); "
            f"salvage with: groundstation salvage {parts[0]}"
        ], result.stderr
        assert "Traceback" not in result.stderr
