"""The command line's contract: help everywhere, one-line usage errors, exit codes."""

from __future__ import annotations

import subprocess
import sys

import pytest


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )


def test_top_level_help_lists_commands() -> None:
    result = run_cli("--help")
    assert result.returncode == 0
    assert "design" in result.stdout


@pytest.mark.parametrize("args", [("--no-such-option",), ("design", "--q11", "abc")])
def test_usage_error_is_one_line_with_exit_code_2(args: tuple[str, ...]) -> None:
    result = run_cli(*args)
    assert result.returncode == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1
    assert lines[0].startswith("groundstation: ")
    assert "Traceback" not in result.stderr
