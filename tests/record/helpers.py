"""Shared helpers of the recording tests: a recorded synthetic session and the node verifier."""

from __future__ import annotations

import contextlib
import json
import os
import shutil
import subprocess
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from groundstation.record import Recorder
from groundstation.record.synthetic import SessionItem, SyntheticSession, play

ROOT = Path(__file__).resolve().parents[2]
NODE_DIR = ROOT / ".cache" / "node"
NODE_PACKAGES = ("@mcap/core@2.2.2", "@foxglove/schemas@2.1.0", "fzstd@0.1.1")
VERIFY_SCRIPT = Path(__file__).with_name("verify_mcap.cjs")


def record_synthetic(
    path: Path, session: SyntheticSession | None = None, **info: object
) -> list[SessionItem]:
    """Record a synthetic session to ``path``; returns every listener call made."""
    items = list((session or SyntheticSession()).items())
    with Recorder(path, {"firmware_version": "1.2.3", **info}) as recorder:
        play(recorder, iter(items))
    return items


def ensure_node_modules() -> Path:
    """Install the TypeScript MCAP reader into the git-ignored cache once (idempotent)."""
    modules = NODE_DIR / "node_modules"
    if all((modules / p.rsplit("@", 1)[0]).is_dir() for p in NODE_PACKAGES):
        return modules
    npm = shutil.which("npm")
    assert npm is not None, "npm is required for the second MCAP implementation"
    subprocess.run(
        [npm, "install", "--prefix", str(NODE_DIR), "--no-audit", "--no-fund", *NODE_PACKAGES],
        check=True,
        capture_output=True,
        timeout=300,
    )
    return modules


def verify_with_node(path: Path) -> dict[str, Any]:
    """Read every message of ``path`` with @mcap/core and validate it against its schema."""
    node = shutil.which("node")
    assert node is not None, "node is required for the second MCAP implementation"
    modules = ensure_node_modules()
    result = subprocess.run(
        [node, str(VERIFY_SCRIPT), str(path)],
        capture_output=True,
        text=True,
        timeout=120,
        env={**os.environ, "NODE_PATH": str(modules)},
        check=False,
    )
    assert result.returncode == 0, result.stderr
    data: dict[str, Any] = json.loads(result.stdout)
    return data


def live_part(path: Path, session: SyntheticSession | None = None) -> Path:
    """``path`` (``NAME.mcap.part``) as a running recorder leaves it, flushed, with no footer.

    The same recording finished is written to ``NAME.mcap`` beside it: the reference.
    """
    final = path.with_name(path.name.removesuffix(".part"))
    recorder = Recorder(final, {"firmware_version": "1.2.3"})
    play(recorder, (session or SyntheticSession()).items())
    recorder.flush()
    data = recorder.part_path.read_bytes()
    recorder.close()
    path.write_bytes(data)
    return path


@contextlib.contextmanager
def tmpfs(directory: Path, size: str) -> Iterator[Path]:
    """A real, small file system at ``directory`` (a full disk gives a real ENOSPC).

    Needs root (CI runs as root); unmounted on exit, whatever happened.
    """
    directory.mkdir(parents=True, exist_ok=True)
    result = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(directory)],
        capture_output=True,
        text=True,
        check=False,
    )
    assert result.returncode == 0, f"cannot mount a tmpfs (root needed): {result.stderr}"
    try:
        yield directory
    finally:
        subprocess.run(["umount", "-l", str(directory)], capture_output=True, check=False)
