"""Decode throughput of the protocol codec against pymavlink, interleaved in one run.

Records a byte stream of TELEMETRY frames (bytes per frame on the first output line, values
varying like a real log) and a MAVLink 2 stream of HIGHRES_IMU messages of similar size (63-byte
payload, 75 wire bytes), then times, round after round:

- ``StreamDecoder.feed`` over 4 KiB chunks (the typed streaming path: one frozen msgspec
  Struct per frame),
- the same decoder over 64-byte chunks (a live link delivers small reads),
- ``batch.decode_telemetry`` over the whole buffer (numpy rows, for logs and replay),
- pymavlink ``MAVLink.parse_buffer`` over 4 KiB chunks.

Rates are medians over the rounds. The machine is shared: only ratios within one run mean
anything. The last lines are ``decode_ratio_vs_pymavlink=<float>`` (streaming path, 4 KiB)
and ``batch_ratio_vs_pymavlink=<float>`` (numpy batch path).

Usage: ``python bench/protocol_decode.py [--frames N] [--rounds R]``
"""

from __future__ import annotations

import argparse
import random
import statistics
import sys
import time
from collections.abc import Callable

from pymavlink.dialects.v20 import common as mavlink2

from protocol.batch import decode_telemetry
from protocol.codec import StreamDecoder, encode
from protocol.messages import Telemetry

CHUNK = 4096


def telemetry_stream(n: int, rng: random.Random) -> bytes:
    frames = []
    angle = 0.0
    for i in range(n):
        angle = 0.98 * angle + rng.gauss(0.0, 0.5)
        frames.append(
            encode(
                Telemetry(
                    t_us=(i * 2000) & 0xFFFFFFFF,
                    ax=rng.randint(-600, 600),
                    ay=rng.randint(-100, 100),
                    az=16384 + rng.randint(-300, 300),
                    gx=rng.randint(-2000, 2000),
                    gy=rng.randint(-200, 200),
                    gz=rng.randint(-200, 200),
                    acc_angle_deg=angle + rng.gauss(0.0, 1.0),
                    gyro_rate_dps=rng.gauss(0.0, 20.0),
                    kf_angle_deg=angle,
                    kf_bias_dps=0.3,
                    enc_left=i // 3,
                    enc_right=i // 3 + rng.randint(-2, 2),
                    u=rng.gauss(0.0, 2.0),
                    J=i * 0.01,
                    mode=3,
                    fault=0,
                    loop_us=rng.randint(700, 900),
                    overruns=0,
                    tx_dropped=0,
                    drive_sat=i // 500,
                    batt_mv=11_900 + rng.randint(-40, 40),
                    duty_left=rng.randint(-255, 255),
                    duty_right=rng.randint(-255, 255),
                ),
                i & 0xFFFF,
            )
        )
    return b"".join(frames)


def mavlink_stream(n: int, rng: random.Random) -> bytes:
    mav = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    out = []
    for i in range(n):
        msg = mav.highres_imu_encode(
            i * 2000,
            *(rng.gauss(0.0, 1.0) for _ in range(9)),
            1000.0 + rng.random(),
            rng.random(),
            rng.random(),
            25.0 + rng.random(),
            0x1FFF,
            0,
        )
        out.append(msg.pack(mav))
    return b"".join(out)


def chunks(data: bytes, size: int) -> list[bytes]:
    return [data[i : i + size] for i in range(0, len(data), size)]


def run_stream(parts: list[bytes]) -> int:
    dec = StreamDecoder()
    n = 0
    for part in parts:
        n += len(dec.feed(part))
    return n


def run_batch(data: bytes) -> int:
    return len(decode_telemetry(data))


def run_mavlink(parts: list[bytes]) -> int:
    mav = mavlink2.MAVLink(None)
    n = 0
    for part in parts:
        msgs = mav.parse_buffer(part)
        if msgs:
            n += len(msgs)
    return n


def timed(fn: Callable[[], int], expected: int) -> float:
    # CPU time, not wall time: on a shared machine a preempted round is not slower code.
    t0 = time.process_time()
    n = fn()
    dt = time.process_time() - t0
    if n != expected:
        raise SystemExit(f"decoded {n} messages, expected {expected}")
    return n / dt


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200_000, help="frames per stream")
    parser.add_argument("--rounds", type=int, default=5, help="interleaved rounds")
    args = parser.parse_args(argv)
    rng = random.Random(1)
    tel = telemetry_stream(args.frames, rng)
    mav = mavlink_stream(args.frames, rng)
    n = args.frames
    tel_4k, tel_64, mav_4k = chunks(tel, CHUNK), chunks(tel, 64), chunks(mav, CHUNK)
    cases: dict[str, Callable[[], int]] = {
        "stream 4 KiB": lambda: run_stream(tel_4k),
        "stream 64 B": lambda: run_stream(tel_64),
        "batch numpy": lambda: run_batch(tel),
        "pymavlink 4 KiB": lambda: run_mavlink(mav_4k),
    }
    rates: dict[str, list[float]] = {name: [] for name in cases}
    for _ in range(args.rounds):
        for name, fn in cases.items():
            rates[name].append(timed(fn, n))
    median = {name: statistics.median(r) for name, r in rates.items()}
    base = median["pymavlink 4 KiB"]
    print(
        f"{n} frames: TELEMETRY {len(tel) / n:.1f} B/frame, MAVLink 2 HIGHRES_IMU "
        f"{len(mav) / n:.1f} B/msg; {args.rounds} interleaved rounds; "
        f"Python {sys.version.split()[0]}"
    )
    print(f"{'decoder':<18}{'median msg/s':>14}{'min':>12}{'max':>12}{'x pymavlink':>13}")
    for name, r in rates.items():
        print(f"{name:<18}{median[name]:>14,.0f}{min(r):>12,.0f}{max(r):>12,.0f}"
              f"{median[name] / base:>13.2f}")  # fmt: skip
    print(f"decode_ratio_vs_pymavlink={median['stream 4 KiB'] / base:.2f}")
    print(f"batch_ratio_vs_pymavlink={median['batch numpy'] / base:.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
