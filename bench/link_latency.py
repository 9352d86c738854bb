"""Frame-to-session latency and PARAM_SET-to-ACK round trip, p50/p99.

Against the simulated robot (the firmware ELF in simavr) when it can be
started, and against the pure-Python pty robot; each figure says which.

- frame -> session: from the robot sending a TELEMETRY frame to a session
  listener's ``on_received``. On the pty robot, the peer stamps ``t_us``
  with this host's monotonic clock, so the figure is exact. On the simulated
  robot ``t_us`` is the MCU clock: it is mapped onto the station clock by the
  link's envelope fit (``groundstation.link.clock``), so the figure is the
  delay above the fastest frame (the path's floor, ~0.1 ms on a pty, is not
  observable one way). ``reader -> listener`` is the session's own hop.
- PARAM_SET -> ACK: ``ParamResult.round_trip_s`` (first send to the
  PARAM_ACK handled by the session thread), alternating two valid sets.

Usage: ``python bench/link_latency.py [--target auto|sim|pty] [--seconds 5] [--sets 200]``;
the last lines are ``<target>_<figure>=<float>``.
"""

from __future__ import annotations

import argparse
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import msgspec
import numpy as np

from groundstation.link.clock import fit_envelope
from groundstation.link.pty_robot import PtyRobot
from groundstation.link.stats import LinkStats
from groundstation.listener import SimTruth, StationEvent
from groundstation.session import Session, SessionOptions
from protocol.codec import Received
from protocol.messages import Params, Telemetry


class Probe:
    """Listener recording, per TELEMETRY frame: t_us, listener time, reader time."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.t_us: list[int] = []
        self.listener_mono_ns: list[int] = []
        self.hop_ns: list[int] = []
        self.enabled = False

    def on_received(self, t_ns: int, received: Received) -> None:
        message = received.message
        if not self.enabled or not isinstance(message, Telemetry):
            return
        mono_ns = time.monotonic_ns()
        wall_ns = time.time_ns()
        with self.lock:
            self.t_us.append(message.t_us)
            self.listener_mono_ns.append(mono_ns)
            self.hop_ns.append(wall_ns - t_ns)

    def on_event(self, t_ns: int, event: StationEvent) -> None:
        pass

    def on_link_stats(self, t_ns: int, stats: LinkStats) -> None:
        pass

    def on_truth(self, t_ns: int, truth: SimTruth) -> None:
        pass


def pct(values_ms: np.ndarray) -> tuple[float, float]:
    p50, p99 = np.percentile(values_ms, [50.0, 99.0])
    return float(p50), float(p99)


def measure(
    session: Session, probe: Probe, *, exact: bool, seconds: float, sets: int, tag: str
) -> None:
    time.sleep(0.5)  # past the start-up PARAM_GET
    probe.enabled = True
    time.sleep(seconds)
    probe.enabled = False
    with probe.lock:
        t_us = np.array(probe.t_us, dtype=np.int64)
        listener_s = np.array(probe.listener_mono_ns, dtype=np.float64) * 1e-9
        hop_ms = np.array(probe.hop_ns, dtype=np.float64) * 1e-6
    if exact:
        # Same clock: listener time minus send time, u32 us arithmetic.
        now_us = (np.array(probe.listener_mono_ns) // 1000) & 0xFFFFFFFF
        latency_ms = ((now_us - t_us) & 0xFFFFFFFF).astype(np.float64) * 1e-3
        kind = "exact (shared host clock)"
    else:
        robot_s = np.unwrap(t_us.astype(np.float64), period=2.0**32) * 1e-6
        mapping = fit_envelope(robot_s, listener_s, bucket_s=0.25)
        fit_ms = (listener_s - mapping.to_station_s(robot_s)) * 1e3
        f50, f99 = pct(fit_ms)
        print(
            f"frame -> session above the link's 20 s envelope fit (drift "
            f"{mapping.drift * 1e6:+.0f} ppm): p50 {f50:.3f} ms, p99 {f99:.3f} ms"
        )
        # simavr's clock follows the wall clock only on average (it is paced every
        # 1 ms of simulated time and falls behind on a busy host), so one line over
        # 20 s does not hold; the delay above the fastest frame of each 0.25 s of
        # robot time does.
        delay_s = listener_s - robot_s
        bucket = np.floor((robot_s - robot_s[0]) / 0.25).astype(np.int64)
        floor_s = np.full(bucket.max() + 1, np.inf)
        np.minimum.at(floor_s, bucket, delay_s)
        latency_ms = (delay_s - floor_s[bucket]) * 1e3
        kind = "above the fastest frame of each 0.25 s (local envelope)"
    p50, p99 = pct(latency_ms)
    h50, h99 = pct(hop_ms)
    print(f"frames measured: {t_us.size} in {seconds:.1f} s")
    print(f"frame -> session latency, {kind}: p50 {p50:.3f} ms, p99 {p99:.3f} ms")
    print(f"reader -> listener hop: p50 {h50:.3f} ms, p99 {h99:.3f} ms")

    base = session.params_state().applied or Params.defaults()
    rtt_ms: list[float] = []
    call_ms: list[float] = []
    for i in range(sets):
        params = msgspec.structs.replace(base, k_phi=30.0 if i % 2 else 29.5)
        start = time.perf_counter()
        result = session.set_params(params)
        call_ms.append((time.perf_counter() - start) * 1e3)
        if not result.ok or result.round_trip_s is None:
            raise SystemExit(f"PARAM_SET {i} failed: {result.outcome} {result.reason}")
        rtt_ms.append(result.round_trip_s * 1e3)
    r50, r99 = pct(np.array(rtt_ms))
    c50, c99 = pct(np.array(call_ms))
    print(f"PARAM_SET -> PARAM_ACK round trip ({sets} sets): p50 {r50:.3f} ms, p99 {r99:.3f} ms")
    print(f"set_params() call incl. station-side checks: p50 {c50:.3f} ms, p99 {c99:.3f} ms")
    stats = session.link_stats()
    print(
        f"link: {stats.frames_per_s:.0f} frames/s, lost {stats.lost}, "
        f"crc {stats.crc_errors}, framing {stats.framing_errors}"
    )
    print(f"{tag}_frame_to_session_ms_p50={p50:.4f}")
    print(f"{tag}_frame_to_session_ms_p99={p99:.4f}")
    print(f"{tag}_param_ack_rtt_ms_p50={r50:.4f}")
    print(f"{tag}_param_ack_rtt_ms_p99={r99:.4f}")


def run_sim(seconds: float, sets: int) -> None:
    from groundstation.sim import SimulatedRobot

    with SimulatedRobot() as sim:
        print(f"target=sim (firmware {sim.elf.name} in simavr, port {sim.port})")
        probe = Probe()
        with Session(sim.port, options=SessionOptions()) as session:
            session.add_listener(probe)
            session.start()
            before = sim.status()
            try:
                measure(session, probe, exact=False, seconds=seconds, sets=sets, tag="sim")
            finally:
                print_sim_pacing(before, sim.status())


def print_sim_pacing(before: dict[str, Any], after: dict[str, Any]) -> None:
    """The simulator's own timing over the measurement: what its t_us stamps carry.

    The harness paces simulated time to the wall clock and, when it falls behind
    (a busy host), runs free to catch up: frames stamped during the lag reach the
    station late by the lag, though no part of the link delayed them.
    """
    wall_s = after["wall_s"] - before["wall_s"]
    sim_s = after["t"] - before["t"]
    stalls = after["stalls"] - before["stalls"]
    stall_s = after["stall_s"] - before["stall_s"]
    print(
        f"simulator over the measurement: {sim_s / wall_s:.3f}x real time, "
        f"largest lag behind the wall clock since start {after['max_lag_s'] * 1e3:.1f} ms, "
        f"pty write stalls {stalls} ({stall_s * 1e3:.1f} ms), "
        f"bytes dropped {after['bytes_dropped'] - before['bytes_dropped']}"
    )
    print(f"sim_max_lag_ms={after['max_lag_s'] * 1e3:.3f}")


def run_pty(seconds: float, sets: int) -> None:
    with tempfile.TemporaryDirectory() as tmp:
        port = Path(tmp) / "ttyROBOT"
        clock = lambda: time.monotonic_ns() // 1000  # noqa: E731 (one-line clock source)
        with PtyRobot(port, telemetry_hz=500.0, t_us_clock=clock):
            print(f"target=pty (pure-Python pty robot at 500 Hz, port {port})")
            probe = Probe()
            with Session(str(port)) as session:
                session.add_listener(probe)
                session.start()
                measure(session, probe, exact=True, seconds=seconds, sets=sets, tag="pty")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--target",
        choices=("auto", "sim", "pty"),
        default="auto",
        help="auto: the simulated robot if it starts, then the pty robot (both figures)",
    )
    parser.add_argument("--seconds", type=float, default=5.0)
    parser.add_argument("--sets", type=int, default=200)
    args = parser.parse_args()
    if args.target in ("auto", "sim"):
        try:
            run_sim(args.seconds, args.sets)
        except Exception as exc:
            if args.target == "sim":
                raise
            print(f"simulated robot unavailable ({type(exc).__name__}: {exc})")
        else:
            print(
                "note: the simulated robot's figures include simavr's clock falling behind "
                "real time on a busy host; the pty robot's are the link's own"
            )
    if args.target in ("auto", "pty"):
        run_pty(args.seconds, args.sets)


if __name__ == "__main__":
    main()
