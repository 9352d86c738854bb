"""The ``groundstation ports`` command's output: a rich table or JSON."""

from __future__ import annotations

import json
import sys

from groundstation.link.port import PortInfo, list_serial_ports

__all__ = ["ports_json", "print_ports"]


def ports_json(ports: list[PortInfo]) -> str:
    """The ports as a JSON array of objects (``usb_id`` is ``VID:PID`` or null)."""
    return json.dumps(
        [
            {
                "device": p.device,
                "description": p.description,
                "usb_id": p.usb_id,
                "vid": p.vid,
                "pid": p.pid,
                "serial_number": p.serial_number,
                "manufacturer": p.manufacturer,
                "location": p.location,
                "hwid": p.hwid,
            }
            for p in ports
        ],
        indent=2,
    )


def print_ports(*, as_json: bool) -> None:
    """List the serial ports on stdout."""
    ports = list_serial_ports()
    if as_json:
        sys.stdout.write(ports_json(ports) + "\n")
        return
    from rich.console import Console
    from rich.table import Table

    console = Console()
    if not ports:
        console.print("no serial ports (ptys and symlinks are never listed)")
        return
    table = Table(title="serial ports")
    for column in ("device", "description", "USB VID:PID", "serial number", "manufacturer"):
        table.add_column(column)
    for p in ports:
        table.add_row(
            p.device,
            p.description,
            p.usb_id or "-",
            p.serial_number or "-",
            p.manufacturer or "-",
        )
    console.print(table)
