"""``groundstation ports``: the OS's serial ports with their USB ids."""

from __future__ import annotations

import json
import subprocess
import sys

from groundstation.link.port import PortInfo, list_serial_ports


def test_list_serial_ports_gives_port_infos() -> None:
    ports = list_serial_ports()
    assert all(isinstance(p, PortInfo) for p in ports)
    assert [p.device for p in ports] == sorted(p.device for p in ports)
    for p in ports:
        assert p.device.startswith("/dev/")
        assert (p.usb_id is None) == (p.vid is None or p.pid is None)


def test_usb_id_is_vid_pid_in_hex() -> None:
    uno = PortInfo("/dev/ttyACM0", "Arduino Uno", 0x2341, 0x43, "7573", "Arduino", "1-1", "")
    assert uno.usb_id == "2341:0043"


def test_ports_json_matches_the_library() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "groundstation", "ports", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    listed = json.loads(result.stdout)
    assert [p["device"] for p in listed] == [p.device for p in list_serial_ports()]
    for entry in listed:
        assert set(entry) >= {"device", "description", "usb_id", "vid", "pid", "serial_number"}


def test_ports_table() -> None:
    result = subprocess.run(
        [sys.executable, "-m", "groundstation", "ports"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert result.returncode == 0, result.stderr
    for port in list_serial_ports():
        assert port.device in result.stdout
    if not list_serial_ports():
        assert "no serial ports" in result.stdout
