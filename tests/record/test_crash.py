"""Crash safety, measured: kill -9 loses at most the last second; SIGTERM, Ctrl-C lose nothing."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from groundstation.record import open_recording, salvage
from groundstation.record._mcapfile import file_state

from .helpers import ROOT, verify_with_node

FLUSH_INTERVAL_S = 1.0
SCHEDULING_SLACK_S = 0.2
"""The flush thread shares two busy cores with the whole test suite."""


class Child:
    """The recording subprocess and the log times it reported as handed over."""

    def __init__(self, out: Path) -> None:
        self.proc = subprocess.Popen(
            [sys.executable, "-m", "tests.record.record_child", str(out)],
            cwd=ROOT,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        self.last_ns = 0
        self.stderr = ""
        self.ready = threading.Event()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()
        assert self.ready.wait(30), "the recording child did not start"

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            if line.strip() == "ready":
                self.ready.set()
            elif line.strip():
                self.last_ns = int(line)

    def stop(self, sig: signal.Signals) -> int:
        os.kill(self.proc.pid, sig)
        code = self.proc.wait(timeout=30)
        self._reader.join(timeout=5)
        assert self.proc.stdout is not None
        assert self.proc.stderr is not None
        self.stderr = self.proc.stderr.read()
        self.proc.stdout.close()
        self.proc.stderr.close()
        return code


@pytest.mark.slow
def test_kill_9_then_salvage_loses_at_most_the_last_second(tmp_path: Path) -> None:
    losses = []
    for n, run_s in enumerate((1.3, 2.6, 3.7)):
        out = tmp_path / f"k{n}.mcap"
        child = Child(out)
        time.sleep(run_s)
        assert child.stop(signal.SIGKILL) == -signal.SIGKILL
        part = out.with_name(out.name + ".part")
        assert not out.exists()
        assert file_state(part).kind == "unfinished"
        report = salvage(part)
        assert report.output == out
        assert report.source_removed
        assert report.messages > 0
        loss_s = (child.last_ns - report.end_ns) / 1e9
        losses.append(loss_s)
        with open_recording(out) as recording:
            assert recording.complete
            assert recording.overview is not None
            assert recording.overview.rebuilt
            assert recording.topics["/telemetry"].count > 0
    sys.stderr.write(f"kill -9 losses (s): {[round(x, 3) for x in losses]}\n")
    assert max(losses) <= FLUSH_INTERVAL_S + SCHEDULING_SLACK_S, losses
    node = verify_with_node(tmp_path / "k2.mcap")
    assert node["errors"] == []
    assert node["topics"]["/telemetry"]["count"] > 0


@pytest.mark.slow
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_sigterm_and_ctrl_c_finish_the_file_and_lose_nothing(
    tmp_path: Path, sig: signal.Signals
) -> None:
    out = tmp_path / "t.mcap"
    child = Child(out)
    time.sleep(1.5)
    code = child.stop(sig)
    assert code in (128 + sig.value, 130), child.stderr
    assert out.exists()
    assert not out.with_name(out.name + ".part").exists()
    assert file_state(out).kind == "complete"
    with open_recording(out) as recording:
        assert recording.notes == []
        assert recording.end_ns >= child.last_ns  # every frame handed over is in the file
        assert recording.overview is not None
        assert not recording.overview.rebuilt
        assert recording.session_end["ended_by"] == "close"


def test_a_recorder_left_open_is_finished_at_interpreter_exit(tmp_path: Path) -> None:
    out = tmp_path / "left.mcap"
    code = (
        "import sys\n"
        "from groundstation.record import Recorder\n"
        "from groundstation.record.synthetic import SyntheticSession, play\n"
        f"rec = Recorder({str(out)!r})\n"
        "play(rec, SyntheticSession(duration_s=1.0).items())\n"
        "sys.exit(3)  # never closed: atexit finishes it\n"
    )
    result = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 3, result.stderr
    assert file_state(out).kind == "complete"
    with open_recording(out) as recording:
        assert recording.topics["/telemetry"].count == 500
        assert recording.notes == []
