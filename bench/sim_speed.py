"""Speed and CPU use of the simulated robot (robot-sim running the real firmware ELF).

Two runs of the armed, balancing robot (TWI reads, encoder edges, 500 Hz
telemetry drained through pyserial): real-time pacing (``--speed 1``) and
free running (``--fast``). For each: the real-time factor (simulated seconds
per wall second, from the harness's cycle counter) and the harness's CPU
time as a share of one core, from ``/proc/PID/stat`` (utime + stime) over
the same wall interval, next to the harness's own ``status`` figures.
Target (issue 4): real time at <= 50 % of one core, >= 2x real time free
running. On a loaded machine the harness gets less than a core, so the run
may fall behind real time: the figures that do not depend on the load are
the simulated MHz per CPU second and, from it, the free-running factor on a
whole core and the core share that one real-time second costs.

    .venv/bin/python bench/sim_speed.py [--seconds S]

The last line is ``sim_realtime_cpu_share=<float>``: harness CPU seconds per
simulated second in the real-time run (= its CPU share of one core when it
keeps real time).
"""

from __future__ import annotations

import argparse
import os
import threading
import time

import serial

from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware
from protocol import messages as msg
from protocol.codec import StreamDecoder, encode
from protocol.spec import Command, Mode

TICKS = os.sysconf("SC_CLK_TCK")


def cpu_s(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    return (int(fields[11]) + int(fields[12])) / TICKS  # utime, stime


class Drain:
    """Reads and decodes every frame, as a station would."""

    def __init__(self, robot: SimulatedRobot) -> None:
        self.port = serial.Serial(robot.port, 1_000_000, timeout=0.02)
        self.decoder = StreamDecoder()
        self.mode = -1
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self.run, daemon=True)
        self.thread.start()

    def run(self) -> None:
        while not self.stop.is_set():
            for r in self.decoder.feed(self.port.read(65536)):
                if isinstance(r.message, msg.Telemetry):
                    self.mode = r.message.mode

    def close(self) -> None:
        self.stop.set()
        self.thread.join(timeout=2)
        self.port.close()


def measure(fast: bool, seconds: float) -> tuple[float, float, float]:
    """(real-time factor, CPU seconds per simulated second, simulated MHz per CPU second)."""
    robot = SimulatedRobot(ensure_firmware(), config=SimConfig(seed=3), fast=fast)
    drain = Drain(robot)
    try:
        deadline = time.monotonic() + 60
        while drain.mode != Mode.READY and time.monotonic() < deadline:
            time.sleep(0.02)
        drain.port.write(encode(msg.CommandMsg(request_id=1, command=int(Command.ARM), arg=0.0), 0))
        robot.wait_event("released", timeout_s=30)
        time.sleep(0.5)
        s0, w0, c0 = robot.status()["t"], time.monotonic(), cpu_s(robot.pid)
        time.sleep(seconds)
        status = robot.status()
        s1, w1, c1 = status["t"], time.monotonic(), cpu_s(robot.pid)
        lost = drain.decoder.stats.lost_frames
    finally:
        drain.close()
        robot.close()
    factor = (s1 - s0) / (w1 - w0)
    share = (c1 - c0) / (w1 - w0)
    per_cpu_s = 16.0 * (s1 - s0) / max(c1 - c0, 1e-9)  # simulated MHz per CPU second
    name = "free-running" if fast else "real time"
    print(
        f"{name:13s} realtime_factor={factor:.3f} cpu_share={share:.3f} "
        f"sim_mhz={16.0 * factor:.1f} sim_mhz_per_cpu_s={per_cpu_s:.1f} "
        f"(harness status: factor {status['realtime_factor']:.3f}, cpu {status['cpu_share']:.3f}, "
        f"max_lag {status['max_lag_s']:.3f} s) mode={drain.mode} lost_frames={lost} "
        f"load1={os.getloadavg()[0]:.1f}"
    )
    return factor, share / factor, per_cpu_s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=5.0, help="wall seconds per measurement")
    a = ap.parse_args()
    _, rt_cost, _ = measure(False, a.seconds)
    fast_factor, _, per_cpu_s = measure(True, a.seconds)
    print(f"free_running_factor={fast_factor:.3f} (on a whole core: {per_cpu_s / 16.0:.2f})")
    print(f"sim_realtime_cpu_share={rt_cost:.4f}")


if __name__ == "__main__":
    main()
