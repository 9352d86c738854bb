"""Where the harness and the firmware ELF live, and building them when missing."""

from __future__ import annotations

import logging
import subprocess
from pathlib import Path

from groundstation.errors import SimError

__all__ = ["DEFAULT_ELF", "HARNESS", "REPO_ROOT", "ensure_firmware", "ensure_harness"]

_log = logging.getLogger(__name__)

REPO_ROOT = Path(__file__).resolve().parents[2]
SIM_DIR = REPO_ROOT / "firmware" / "sim"
HARNESS = SIM_DIR / "build" / "robot-sim"
DEFAULT_ELF = REPO_ROOT / "firmware" / "build" / "robot.elf"
TEST_ELF_DIR = SIM_DIR / "build" / "tests"
PROTOCOL_HEADER = REPO_ROOT / "protocol" / "c" / "proto_gen.h"
"""The generated protocol header: the harness takes the IMU mounting table from it."""


def _newest_source_mtime() -> float:
    sources = [
        *SIM_DIR.glob("src/*.[ch]"),
        *SIM_DIR.glob("tests/*.c"),
        SIM_DIR / "Makefile",
        PROTOCOL_HEADER,
    ]
    return max((p.stat().st_mtime for p in sources if p.exists()), default=0.0)


def _make(directory: Path, what: str) -> None:
    """Run ``make -s -C directory``; a failure is one SimError line."""
    _log.info("building %s: make -s -C %s", what, directory)
    try:
        done = subprocess.run(
            ["nice", "make", "-s", "-C", str(directory)],
            capture_output=True,
            text=True,
            timeout=600,
            check=False,
        )
    except (OSError, subprocess.TimeoutExpired) as exc:
        raise SimError(f"cannot build {what}: {exc} (run: make -C {directory})") from exc
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        last = lines[-1] if lines else f"make exited with {done.returncode}"
        raise SimError(f"building {what} failed: {last} (run: make -C {directory})")


def ensure_harness(*, build: bool = True) -> Path:
    """The robot-sim binary, built (``make -C firmware/sim``) if missing or stale.

    Parameters
    ----------
    build
        Build when needed; with False a missing binary is an error.

    Raises
    ------
    SimError
        The harness is missing and cannot be built.

    """
    if not (SIM_DIR / "Makefile").exists():
        raise SimError(f"the simulator harness sources are missing: {SIM_DIR}/Makefile")
    stale = not HARNESS.exists() or HARNESS.stat().st_mtime < _newest_source_mtime()
    if stale:
        if not build:
            raise SimError(f"the simulator is not built: run make -C {SIM_DIR}")
        _make(SIM_DIR, "the simulator harness")
        if not HARNESS.exists():
            raise SimError(f"make -C {SIM_DIR} did not produce {HARNESS}")
    return HARNESS


def ensure_firmware(elf: Path | None = None, *, build: bool = True) -> Path:
    """The firmware ELF to run: ``elf``, or ``firmware/build/robot.elf`` built if needed.

    Raises
    ------
    SimError
        The ELF does not exist (and, for the default one, cannot be built).

    """
    if elf is not None:
        path = Path(elf)
        if not path.is_file():
            raise SimError(f"firmware ELF not found: {path}")
        return path
    if not DEFAULT_ELF.is_file() and build and (REPO_ROOT / "firmware" / "Makefile").exists():
        _make(REPO_ROOT / "firmware", "the firmware")
    if not DEFAULT_ELF.is_file():
        raise SimError(f"firmware ELF not found: {DEFAULT_ELF} (run: make -C firmware)")
    return DEFAULT_ELF
