"""``groundstation ui`` with a wrong option: one line, the README's exit code, no server started.

Each case runs the real command line (a subprocess) and measures how long the
answer took: a usage error is found before the robot file is read, the
simulator started or the web server bound (which printed "(viser) Server
stopped" and took 11 s).
"""

from __future__ import annotations

import subprocess
import sys
import time

import pytest

from groundstation.ui.ui_options import ui_option_problem

# The command line's own start-up (python, typer) on a loaded 2-core machine; starting
# the simulator and the server takes several times this.
ANSWER_WITHIN_S = 8.0


def run_ui(*args: str) -> tuple[subprocess.CompletedProcess[str], float]:
    start = time.monotonic()
    result = subprocess.run(
        [sys.executable, "-m", "groundstation", "ui", *args],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    return result, time.monotonic() - start


@pytest.mark.parametrize(
    ("args", "code", "words"),
    [
        (("--http-port", "99999"), 2, "--http-port 99999 is out of range 0..65535"),
        (("--http-port", "-1"), 2, "--http-port -1 is out of range"),
        (("--token-file", "/tmp/token"), 2, "are for --allow-remote"),
        (("--remote-name", "bench"), 2, "are for --allow-remote"),
        (("--serial", "/dev/nonexistent"), 1, "--serial /dev/nonexistent: no such port"),
    ],
)
def test_a_wrong_option_is_one_line_with_its_exit_code_before_anything_starts(
    args: tuple[str, ...], code: int, words: str
) -> None:
    result, took_s = run_ui(*args)
    assert result.returncode == code, result.stderr
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1, lines
    assert lines[0].startswith("groundstation: ")
    assert words in lines[0]
    assert "Server stopped" not in result.stdout + result.stderr  # no server was started
    assert result.stdout == ""
    assert took_s < ANSWER_WITHIN_S


def test_a_pyserial_url_is_not_looked_for_as_a_file() -> None:
    assert (
        ui_option_problem(
            serial="socket://localhost:7777",
            http_port=8080,
            allow_remote=False,
            token_file=None,
            remote_names=(),
        )
        is None
    )
    problem = ui_option_problem(
        serial="/dev/ttyNOPE0", http_port=0, allow_remote=False, token_file=None, remote_names=()
    )
    assert problem is not None and problem.exit_code == 1
