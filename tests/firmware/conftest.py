"""Fixtures of the firmware tests: build what they need with make (clean clone in CI)."""

from __future__ import annotations

import subprocess
from pathlib import Path

import pytest

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"
HOST_BUILD = FIRMWARE / "build" / "host"


def _make(*targets: str) -> None:
    result = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), *targets],
        capture_output=True,
        text=True,
        check=False,
    )
    if result.returncode != 0:
        pytest.fail(f"make {' '.join(targets)} failed:\n{result.stdout}\n{result.stderr}")


@pytest.fixture(scope="session")
def host_tools() -> Path:
    """Directory holding the host-compiled CLIs (kf_cli, lqr_cli, ...)."""
    _make("tools")
    return HOST_BUILD


@pytest.fixture(scope="session")
def robot_elf() -> Path:
    """The AVR image, built with make."""
    _make("all")
    return FIRMWARE / "build" / "robot.elf"
