"""The ``groundstation ui`` options checked before anything starts: one line, no server.

A usage error (options that cannot work together, a port number no socket
has) is found here, before the robot file is read, the simulator started or
the web server bound, so it answers at once with exit code 2; a serial port
that is not there is a runtime error (exit code 1), found here too, before a
server was started only to be stopped again.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from groundstation.ui.server import is_loopback, remote_host_refusal

__all__ = ["OptionProblem", "ui_option_problem"]

MAX_TCP_PORT = 65535


@dataclass(frozen=True, slots=True)
class OptionProblem:
    """Why ``groundstation ui`` cannot start with these options, and its exit code."""

    reason: str
    kind: Literal["usage", "runtime"]

    @property
    def exit_code(self) -> int:
        """2 for a usage error, 1 for a runtime one (the README's codes)."""
        return 2 if self.kind == "usage" else 1


def _is_device_path(port: str) -> bool:
    # pyserial URLs (socket://, rfc2217://, loop://) name no file to look for.
    return "://" not in port


def ui_option_problem(
    *,
    serial: str | None,
    http_port: int,
    allow_remote: bool,
    token_file: Path | None,
    remote_names: tuple[str, ...],
    sim: bool = False,
    host: str = "127.0.0.1",
) -> OptionProblem | None:
    """The first problem with the ``ui`` options, or None when they can be tried.

    The server's own checks (``groundstation.ui.server.start_server``) stay the
    final judge; this only answers earlier, and says which option is wrong.
    """
    if sim and serial is not None:
        return OptionProblem("choose one of --serial PORT and --sim", "usage")
    if not allow_remote and not is_loopback(host):
        return OptionProblem(remote_host_refusal(host), "usage")
    if (token_file is not None or remote_names) and not allow_remote:
        return OptionProblem("--token-file and --remote-name are for --allow-remote", "usage")
    if not 0 <= http_port <= MAX_TCP_PORT:
        return OptionProblem(
            f"--http-port {http_port} is out of range 0..{MAX_TCP_PORT} (0: any free port)",
            "usage",
        )
    if serial is not None and _is_device_path(serial) and not Path(serial).exists():
        return OptionProblem(
            f"--serial {serial}: no such port (is the robot plugged in? "
            "`groundstation ports` lists them)",
            "runtime",
        )
    return None
