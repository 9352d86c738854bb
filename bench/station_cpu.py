"""CPU share of the station process: ``groundstation ui`` at 500 Hz telemetry, one client open.

The robot is the pure-Python pty robot at 500 Hz (so the simulator's CPU is not
counted, and the figure is the station's alone); the client is a raw viser
websocket client that receives everything a browser tab would (headless
chromium's software rendering would compete for the same 2 cores). The
station's CPU time is read from ``/proc/<pid>/stat`` over ``--seconds`` after a
warm-up. Target (issue 6): under 30 % of one core.

Usage: ``.venv/bin/python bench/station_cpu.py [--seconds 10]``; the last line is
``station_cpu_percent=<float>``.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundstation.link.pty_robot import PtyRobot  # noqa: E402
from tests.proof.wsclient import WsClient  # noqa: E402


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    utime, stime = int(fields[11]), int(fields[12])
    return (utime + stime) / os.sysconf("SC_CLK_TCK")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0)
    parser.add_argument("--warmup", type=float, default=3.0)
    args = parser.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        port = Path(tmp) / "ttyROBOT"
        with PtyRobot(port, telemetry_hz=500.0) as robot:
            proc = subprocess.Popen(
                [
                    str(ROOT / ".venv/bin/groundstation"),
                    "ui",
                    "--serial",
                    str(port),
                    "--http-port",
                    "0",
                ],
                stdout=subprocess.DEVNULL,
                stderr=subprocess.PIPE,
                text=True,
                cwd=tmp,
                env={**os.environ, "PYTHONUNBUFFERED": "1"},
            )
            try:
                assert proc.stderr is not None
                url = ""
                for line in proc.stderr:
                    if " live on " in line:
                        url = line.split(" live on ")[1].split()[0].rstrip(",")
                        break
                if not url:
                    raise SystemExit("station did not start")
                client = WsClient(url)
                time.sleep(args.warmup)
                c0, w0 = cpu_s(proc.pid), time.monotonic()
                f0 = robot.sent_frames
                time.sleep(args.seconds)
                c1, w1 = cpu_s(proc.pid), time.monotonic()
                f1 = robot.sent_frames
                received = len(client.messages)
                client.close()
            finally:
                proc.terminate()
                proc.wait(20)
    share = (c1 - c0) / (w1 - w0) * 100.0
    print(f"robot sent {(f1 - f0) / (w1 - w0):.0f} frames/s; client got {received} messages")
    print(f"station process CPU: {c1 - c0:.2f} s over {w1 - w0:.1f} s wall")
    print(f"station_cpu_percent={share:.1f}")


if __name__ == "__main__":
    main()
