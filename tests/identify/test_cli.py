"""The identification through the command line, as a user runs it: the run, then the fit."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.design.robot_design import robot_model
from groundstation.robot import load_robot

pytestmark = [pytest.mark.sim, pytest.mark.slow]

ROBOT = Path(__file__).resolve().parents[1] / "robots" / "ident_heavy.toml"


def _gs(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=600,
        check=False,
    )


def test_an_identification_run_and_identify_recover_a21_and_b2(tmp_path: Path) -> None:
    record = tmp_path / "ident.mcap"
    run = _gs(
        "sim", "--headless", "--identify-run", "--robot", str(ROBOT), "--duration", "20",
        "--fast", "--record", str(record),
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert f"fit it: groundstation identify {record}" in run.stdout
    fit = _gs("identify", str(record), "--json")
    assert fit.returncode == 0, fit.stderr
    found = json.loads(fit.stdout)
    model = robot_model(load_robot(ROBOT), 2, "wheeled")
    a21, b2 = float(model.A[1, 0]), float(model.B[1, 0])
    assert found["a21"] == pytest.approx(a21, rel=0.10)
    assert found["b2"] == pytest.approx(b2, rel=0.10)


def test_the_run_needs_a_recording_and_makes_its_own_pushes() -> None:
    no_record = _gs("sim", "--headless", "--identify-run")
    assert no_record.returncode == 2
    assert no_record.stderr == (
        "groundstation: --identify-run needs --record FILE.mcap (the fit reads the recording)\n"
    )
    pushed = _gs("sim", "--headless", "--identify-run", "--record", "x.mcap", "--push", "6:1")
    assert pushed.returncode == 2
    assert "drop --push/--motor-model" in pushed.stderr
