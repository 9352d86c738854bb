"""The headless run (body of ``groundstation sim --headless``) through the real session."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.errors import SimError
from groundstation.sim.headless import Push, run_headless

pytestmark = pytest.mark.sim


def test_push_parses_t_colon_rate() -> None:
    assert Push.parse("6:1.0") == Push(6.0, 1.0)
    assert Push.parse("2.5:-0.5") == Push(2.5, -0.5)
    for bad in ("6", "a:1", "-1:1", "1:nan"):
        with pytest.raises(SimError, match="push"):
            Push.parse(bad)


def test_headless_run_records_and_summarises(tmp_path: Path) -> None:
    lines: list[str] = []
    record = tmp_path / "run.mcap"
    summary = run_headless(
        duration_s=3.0,
        pushes=[Push(3.0, 0.5)],
        seed=2,
        fast=True,
        record=record,
        progress=lines.append,
    )
    assert summary.frames > 1400
    assert summary.lost == 0
    assert summary.crc_errors == 0
    assert summary.released_t_s is not None
    assert len(summary.pushes) == 1
    assert summary.pushes[0].rate_rad_s == 0.5
    assert summary.pushes[0].max_tilt_deg > 0.5
    assert summary.final_mode == "armed"
    assert record.exists()
    assert record.stat().st_size > 10_000
    assert len(lines) >= 2
    text = "\n".join(summary.lines())
    assert "lost 0" in text
    assert "push 0.5 rad/s" in text


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", "sim", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def test_cli_sim_headless_prints_a_summary() -> None:
    result = _cli("--headless", "--duration", "2", "--fast", "--push", "2.5:0.5", "--seed", "4")
    assert result.returncode == 0, result.stderr
    out = result.stdout
    assert "lost 0" in out
    assert "push 0.5 rad/s at t=" in out
    first, second = out.splitlines()[:2]
    # The gains designed from the robot file, applied before arming, then one line a second.
    assert first.startswith("gains from the robot file (wheeled model): k_phi ")
    assert "t=" in second


def test_cli_sim_bad_push_is_a_usage_error() -> None:
    result = _cli("--headless", "--push", "soon:1")
    assert result.returncode == 2
    assert result.stderr.strip().count("\n") == 0
    assert "T:RATE" in result.stderr
