"""groundstation bringup's usage errors: one line, exit 2, before anything starts."""

from __future__ import annotations

import subprocess
import sys

import pytest


@pytest.mark.parametrize("args", [[], ["--sim", "--serial", "/dev/ttyUSB0"]])
def test_bringup_needs_one_robot(args: list[str]) -> None:
    done = subprocess.run(
        [sys.executable, "-m", "groundstation", "bringup", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 2
    assert done.stderr == "groundstation: bringup needs exactly one of --serial PORT and --sim\n"
    assert done.stdout == ""


def test_a_bad_robot_file_is_one_line() -> None:
    done = subprocess.run(
        [sys.executable, "-m", "groundstation", "bringup", "--sim", "--robot", "/nonexistent.toml"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 1
    assert len(done.stderr.splitlines()) == 1
    assert "/nonexistent.toml" in done.stderr
