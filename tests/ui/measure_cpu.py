"""Station CPU at 500 Hz telemetry with one browser tab: ``python -m tests.ui.measure_cpu``.

Three processes, so that only the station is measured: a protocol-speaking pty
robot streaming TELEMETRY at 500 Hz (``groundstation.link.pty_robot``), the
station (``groundstation ui --serial PTY``), and headless Chromium with the page
open. The station's utime+stime from /proc over the window, as % of one core.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

from tests.ui.conftest import CHROMIUM_ARGS, VIEWPORT


def _cpu_s(pid: int) -> float:
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, default=8077)
    ap.add_argument("--seconds", type=float, default=30.0)
    ap.add_argument("--hz", type=float, default=500.0)
    ap.add_argument("--no-browser", action="store_true")
    args = ap.parse_args()
    tmp = Path(tempfile.mkdtemp(prefix="ui-cpu-"))
    port_path = tmp / "ttyROBOT"
    robot = subprocess.Popen(
        [
            sys.executable,
            "-c",
            "import sys, time; from groundstation.link.pty_robot import PtyRobot; "
            f"r = PtyRobot({str(port_path)!r}, telemetry_hz={args.hz}).start(); "
            "time.sleep(1e6)",
        ],
    )
    station = None
    try:
        while not port_path.exists():
            time.sleep(0.05)
        station = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "groundstation",
                "ui",
                "--serial",
                str(port_path),
                "--http-port",
                str(args.port),
            ],
        )
        url = f"http://127.0.0.1:{args.port}"
        for _ in range(300):
            try:
                urllib.request.urlopen(url, timeout=1)
                break
            except OSError:
                time.sleep(0.2)
        from playwright.sync_api import sync_playwright

        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
            if not args.no_browser:
                page = browser.new_page(viewport=VIEWPORT)
                page.goto(url)
                page.get_by_role("button", name="Apply", exact=True).wait_for(timeout=180_000)
            time.sleep(5.0)  # settle
            c0, t0 = _cpu_s(station.pid), time.monotonic()
            time.sleep(args.seconds)
            c1, t1 = _cpu_s(station.pid), time.monotonic()
            browser.close()
        share = 100.0 * (c1 - c0) / (t1 - t0)
        tab = "no browser" if args.no_browser else "one browser tab"
        sys.stdout.write(
            f"station_cpu_percent_of_core={share:.1f} ({args.hz:g} Hz telemetry, {tab}, "
            f"{t1 - t0:.0f} s, load {os.getloadavg()[0]:.1f})\n"
        )
    finally:
        for proc in (station, robot):
            if proc is not None:
                proc.terminate()
                try:
                    proc.wait(10)
                except subprocess.TimeoutExpired:
                    proc.kill()


if __name__ == "__main__":
    main()
