import logging
import socket
import subprocess
import sys

import pytest

from groundstation.ui.server import UiError, is_loopback, start_server


def test_binds_loopback_on_the_port_asked_for():
    server, address = start_server("127.0.0.1", 0)
    try:
        assert address.host == "127.0.0.1"
        assert address.port == server.get_port() > 0
        assert address.url == f"http://127.0.0.1:{address.port}"
        with socket.create_connection(("127.0.0.1", address.port), timeout=2):
            pass
    finally:
        server.stop()


def test_a_busy_port_is_an_error_not_a_silent_move():
    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen()
        port = squatter.getsockname()[1]
        with pytest.raises(UiError, match=f"HTTP port {port} is busy"):
            start_server("127.0.0.1", port)


def test_a_remote_host_needs_the_explicit_flag_and_warns(caplog):
    with pytest.raises(UiError, match="--allow-remote"):
        start_server("0.0.0.0", 0)
    with caplog.at_level(logging.WARNING, logger="groundstation.ui.server"):
        server, address = start_server("0.0.0.0", 0, allow_remote=True)
    server.stop()
    assert address.host == "0.0.0.0"
    assert any("no authentication" in r.getMessage() for r in caplog.records)


@pytest.mark.parametrize(
    ("host", "loopback"),
    [
        ("127.0.0.1", True),
        ("127.3.2.1", True),
        ("::1", True),
        ("localhost", True),
        ("0.0.0.0", False),
        ("192.168.1.5", False),
        ("::", False),
    ],
)
def test_loopback_detection(host, loopback):
    assert is_loopback(host) is loopback


def test_cli_reports_a_busy_port_in_one_line_before_starting_a_robot():
    with socket.socket() as squatter:
        squatter.bind(("127.0.0.1", 0))
        squatter.listen()
        port = squatter.getsockname()[1]
        result = subprocess.run(
            [sys.executable, "-m", "groundstation", "ui", "--sim", "--http-port", str(port)],
            capture_output=True,
            text=True,
            timeout=60,
            check=False,
        )
    assert result.returncode == 1
    lines = result.stderr.strip().splitlines()
    assert lines == [
        f"groundstation: HTTP port {port} is busy on 127.0.0.1 (another station or program uses it)"
    ]


def test_cli_refuses_a_remote_host_without_the_flag_and_both_robots():
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "ui", "--host", "0.0.0.0"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2  # a usage error, found before anything starts
    assert "--allow-remote" in r.stderr
    assert len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run(
        [sys.executable, "-m", "groundstation", "ui", "--sim", "--serial", "/dev/null"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert r.returncode == 2
    assert r.stderr.strip() == "groundstation: choose one of --serial PORT and --sim"
