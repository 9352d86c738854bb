"""CPU time of the firmware's control iteration, measured in the simulated robot.

Runs the real ``firmware/build/robot.elf`` in robot-sim (free running, then
real time), reads TELEMETRY through pyserial and prints ``loop_us`` (the
iteration's CPU time, measured by the firmware with Timer1 from the tick to
the end of its work, ISRs included) as a share of the loop period, in READY
and while ARMED and balancing; plus the harness's speed and CPU use.

    .venv/bin/python bench/firmware_cycles.py [--seconds S] [--motor-model dc|ideal_force]

``--motor-model`` picks the simulated drive (default: the simulator's default); the
firmware's ``drive_mode`` is set to match by PARAM_SET before ARM (1: the DC-motor
drive, which inverts the motor model every iteration; 0: duty = u / u_max).

Then the ARMED phase with the 4-state position-hold law at its worst case
(``q_xdot`` non-zero, so no zero weight is skipped in J), its gains sent by
PARAM_SET before ARM, over the budget's window (``firmware/README.md``: 0.1 s to
5 s after the release, whatever ``--seconds``). Its loop_us grows with wheel speed
(every encoder edge is an interrupt), so the first 2 s, the fastest part of the
release, are printed too.

The Kalman filter's covariance starts from 0 at the end of calibration (READY) and
reaches its fixed point ~7 s later at the paper's tuning and 500 Hz; from then on each
step skips its recursion (``firmware/core/kalman.h``), ~2,000 cycles less. The budget is
the iteration before that: both ARMED phases print the two apart, and the shares below
are of the iterations before P's fixed point.

The last lines are ``loop_share_of_period=<float>`` (mean ARMED loop_us / period,
the paper's 2-state law) and ``loop_share_of_period_4state=<float>``.
"""

from __future__ import annotations

import argparse
import json
import statistics
import subprocess
import time
from pathlib import Path

import msgspec
import serial

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, design_lqr
from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware, ensure_harness
from protocol import messages as msg
from protocol.codec import StreamDecoder, encode
from protocol.spec import Command, Mode


class Reader:
    def __init__(self, robot: SimulatedRobot) -> None:
        self.port = serial.Serial(robot.port, 1_000_000, timeout=0.02)
        self.decoder = StreamDecoder()
        self.telemetry: list[msg.Telemetry] = []
        self.hello: list[msg.Hello] = []

    def pump(self, until: float) -> None:
        deadline = time.monotonic() + until
        while time.monotonic() < deadline:
            for r in self.decoder.feed(self.port.read(65536)):
                if isinstance(r.message, msg.Telemetry):
                    self.telemetry.append(r.message)
                elif isinstance(r.message, msg.Hello):
                    self.hello.append(r.message)
            if self.telemetry and self.telemetry[-1].t_us * 1e-6 >= self.stop_t_s:
                return

    def wait_ready(self, wall_s: float = 60.0) -> None:
        """Read until the firmware reports READY (boot and calibration done)."""
        self.stop_t_s = float("inf")
        deadline = time.monotonic() + wall_s
        while not any(t.mode == Mode.READY for t in self.telemetry) and time.monotonic() < deadline:
            self.pump(0.05)

    def run_until(self, t_s: float, wall_s: float = 120.0) -> None:
        self.stop_t_s = t_s
        self.pump(wall_s)

    def t_s(self) -> float:
        return self.telemetry[-1].t_us * 1e-6 if self.telemetry else 0.0


def summary(name: str, loops: list[int], period_us: float) -> float:
    if not loops:
        print(f"{name:7s} no samples")
        return float("nan")
    ordered = sorted(loops)
    p99 = ordered[min(len(ordered) - 1, int(0.99 * len(ordered)))]
    mean = statistics.fmean(loops)
    med = statistics.median(loops)
    print(
        f"{name:7s} n={len(loops):5d}  loop_us mean={mean:7.1f} median={med:6.0f}"
        f" p99={p99:5d} max={max(loops):5d}"
        f"  share of {period_us:.0f} us: mean={mean / period_us:.3f} p99={p99 / period_us:.3f}"
    )
    return mean / period_us


def worst_case_four_state(drive_mode: int) -> msg.Params:
    """POSITION_HOLD_WEIGHTS with q_xdot = 1: every J term computed (the slowest iteration)."""
    weights = (POSITION_HOLD_WEIGHTS[0], 1.0, *POSITION_HOLD_WEIGHTS[2:])
    gains = design_lqr(weights, 3.0).gains
    q = dict(zip(("q_x", "q_xdot", "q_phi", "q_phidot"), weights, strict=True))
    return msgspec.structs.replace(
        msg.Params.defaults(), **gains, **q, r=3.0, drive_mode=drive_mode
    )


BUDGET_WINDOW_S = 5.0
# Seconds after READY (the filter's reset) where the covariance reaches its fixed point
# (step 3,418 at the paper's tuning and 500 Hz, 6.8 s; test_kalman prints it): iterations
# up to the first are still converging, from the second on they skip P's recursion.
KF_CONVERGING_UNTIL_S = 6.8
KF_STEADY_FROM_S = 7.5
# The 4-state phase runs on this long after the release to show the steady iteration too.
STEADY_WINDOW_END_S = 11.0


def split_at_fixed_point(
    tel: list[msg.Telemetry], t_released: float, seconds: float, t_ready: float
) -> tuple[list[int], list[int]]:
    """ARMED loop_us from 0.1 s after the release: before and after the filter's fixed point."""
    window = [
        t
        for t in tel
        if t.mode == Mode.ARMED and t_released + 0.1 < t.t_us * 1e-6 <= t_released + seconds
    ]
    return (
        [t.loop_us for t in window if t.t_us * 1e-6 <= t_ready + KF_CONVERGING_UNTIL_S],
        [t.loop_us for t in window if t.t_us * 1e-6 > t_ready + KF_STEADY_FROM_S],
    )


def armed_share_four_state(elf: Path, config: SimConfig, drive_mode: int) -> float:
    """Mean ARMED loop_us / period with the worst-case 4-state gains, over the budget window."""
    with SimulatedRobot(elf, config=config, fast=True) as robot:
        rd = Reader(robot)
        rd.wait_ready()
        t_ready = rd.t_s()
        params = worst_case_four_state(drive_mode)
        rd.port.write(encode(msg.ParamSet(request_id=1, params=params), 0))
        rd.run_until(rd.t_s() + 0.5)  # applied within a few iterations
        rd.port.write(encode(msg.CommandMsg(request_id=2, command=int(Command.ARM), arg=0.0), 1))
        t_released = robot.wait_event("released", timeout_s=30)["t"]
        rd.run_until(t_released + STEADY_WINDOW_END_S)
        period_us = 1e6 / (rd.hello[-1].loop_hz if rd.hello else 500)

        def armed(from_s: float, until_s: float) -> list[int]:
            return [
                t.loop_us
                for t in rd.telemetry
                if t.mode == Mode.ARMED and from_s < t.t_us * 1e-6 <= until_s
            ]

        start = t_released + 0.1
        summary("ARMED 4-state (q_xdot = 1), first 2 s", armed(start, t_released + 2.0), period_us)
        steady = t_ready + KF_STEADY_FROM_S
        summary(
            f"ARMED 4-state, Kalman P at its fixed point ({steady - t_released:.1f}"
            f"-{STEADY_WINDOW_END_S:.0f} s)",
            armed(max(start, steady), t_released + STEADY_WINDOW_END_S),
            period_us,
        )
        end = min(t_released + BUDGET_WINDOW_S, t_ready + KF_CONVERGING_UNTIL_S)
        name = f"ARMED 4-state (q_xdot = 1), 0.1-{end - t_released:.1f} s"
        return summary(name, armed(start, end), period_us)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="simulated seconds per phase")
    ap.add_argument(
        "--motor-model",
        choices=("dc", "ideal_force"),
        default=SimConfig().motor_model,
        help="the simulated drive (default: the simulator's)",
    )
    args = ap.parse_args()
    elf = ensure_firmware()
    config = SimConfig(seed=1, motor_model=args.motor_model)
    drive_mode = 1 if args.motor_model == "dc" else 0
    print(f"motor model {args.motor_model}, firmware drive_mode {drive_mode}")

    with SimulatedRobot(elf, config=config, fast=True) as robot:
        rd = Reader(robot)
        rd.wait_ready()
        t_ready = rd.t_s()
        drive = msgspec.structs.replace(msg.Params.defaults(), drive_mode=drive_mode)
        rd.port.write(encode(msg.ParamSet(request_id=9, params=drive), 2))
        rd.run_until(t_ready + args.seconds)
        loop_hz = rd.hello[-1].loop_hz if rd.hello else 500
        period_us = 1e6 / loop_hz
        rd.port.write(encode(msg.CommandMsg(request_id=1, command=int(Command.ARM), arg=0.0), 0))
        t_released = robot.wait_event("released", timeout_s=30)["t"]
        # balancing, before the slow accelerating-lean mode grows (see tests/sim/test_firmware.py)
        rd.run_until(t_released + args.seconds)
        status = robot.status()
        tel = rd.telemetry
        ready = [t.loop_us for t in tel if t.mode == Mode.READY and t.t_us * 1e-6 > t_ready + 0.1]
        armed, armed_steady = split_at_fixed_point(tel, t_released, args.seconds, t_ready)
        median = statistics.median(armed) if armed else 0.0
        slow = [t for t in tel if t.mode == Mode.ARMED and t.loop_us > 1.4 * median]
        print(
            f"firmware {elf} at {loop_hz} Hz (period {period_us:.0f} us), loop_us from TELEMETRY:"
        )
        summary("READY", ready, period_us)
        share = summary("ARMED, Kalman P converging", armed, period_us)
        summary("ARMED, P at its fixed point", armed_steady, period_us)
        print(f"ARMED iterations > 1.4x median (HELLO heartbeat, EVENT frames): {len(slow)}")
        last = tel[-1]
        print(
            f"overruns (total): {last.overruns}, tx_dropped: {last.tx_dropped},"
            f" frames lost: {rd.decoder.stats.lost_frames},"
            f" simulation stalls for the reader: {status['stalls']}"
        )

    # Free running without a reader (bytes dropped, no pty cost): the simulator alone.
    done = subprocess.run(
        [str(ensure_harness()), "--fast", f"--duration={2 * args.seconds}", str(elf)],
        capture_output=True,
        text=True,
        check=False,
        timeout=300,
    )
    end = json.loads(done.stdout.strip().splitlines()[-1])
    per_core = end["sim_mhz"] / max(end["cpu_share"], 1e-9)
    print(
        f"harness free running (READY, no reader): {end['sim_mhz']:.1f} simulated MHz"
        f" = {end['realtime_factor']:.2f}x real time, {end['cpu_share'] * 100:.0f} % of one core"
        f" ({per_core:.1f} MHz per CPU-second: real time needs ~{1600 / per_core:.0f} % of a"
        " core on an idle machine)"
    )

    with SimulatedRobot(elf, config=SimConfig(seed=1)) as robot:
        rd = Reader(robot)
        rd.stop_t_s = float("inf")
        rd.pump(args.seconds)
        a = robot.status()
        rd.pump(args.seconds)
        b = robot.status()
        cpu = b["cpu_share"]
        rtf = (b["t"] - a["t"]) / (b["wall_s"] - a["wall_s"])
        print(
            f"harness in real time (with a pyserial reader): {cpu * 100:.0f} % of one core,"
            f" real-time factor {rtf:.3f}, max lag {b['max_lag_s'] * 1000:.1f} ms"
        )
    share4 = armed_share_four_state(elf, config, drive_mode)
    print(f"loop_share_of_period={share:.4f}")
    print(f"loop_share_of_period_4state={share4:.4f}")


if __name__ == "__main__":
    main()
