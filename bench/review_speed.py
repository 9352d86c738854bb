"""Review speed on a big recording: open + summary, seek, whole-session overview plots.

Targets (issue 7): a 1 h recording at 500 Hz opens with its summary in
<= 300 ms, seeks in <= 50 ms, and shows the overview plots in <= 100 ms.

The file is written once with the real ``Recorder``, called directly (no
session, no wire round trip: that is what makes an hour take about a minute
rather than an hour) with the topic mix of a simulated session: ``/telemetry``,
``/imu/raw`` and ``/sim/truth`` at 500 Hz, ``/tf`` at 50 Hz, ``/link`` and a
HELLO every second, a push a minute, new gains every 10 minutes. The recorder
is flushed every recorded second, as its background thread does live, so the
chunks are one second each like a real recording's. It is cached in
``.cache/review_speed/`` (git-ignored); ``--regenerate`` rewrites it.

What is measured (median of repeats, each with a freshly opened file where it
matters; the OS page cache is warm after the first run, which is the usual
case for a file one is reviewing):

- ``open_ms``: ``open_review`` + ``summary()`` (summary section, metadata and
  the overview attachment read and decoded, the inspect numbers computed).
- ``seek_ms``: ``frame_at`` at a random time on an opened file with a cold
  bucket cache (one chunk read and decoded).
- ``overview_ms``: from the opened file, the overview plot columns
  (``overview_series``) decimated to the panel's pixel width, as the replay
  UI sends them.
- ``window_ms`` (no target): a cold 10 s window (the plots around the chosen
  time), which the UI fills progressively after the seek.

Usage: ``.venv/bin/python bench/review_speed.py [--hours H] [--regenerate]``
"""

from __future__ import annotations

import argparse
import math
import random
import statistics
import sys
import time
from pathlib import Path

import msgspec
import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from groundstation.link.stats import LinkStats  # noqa: E402
from groundstation.listener import SimTruth, StationEvent  # noqa: E402
from groundstation.record import Recorder  # noqa: E402
from groundstation.review import open_review  # noqa: E402
from groundstation.review.overview_series import overview_series  # noqa: E402
from groundstation.ui.decimate import minmax_envelope  # noqa: E402
from protocol.codec import Received  # noqa: E402
from protocol.messages import Hello, ParamAck, Params, Telemetry  # noqa: E402
from protocol.spec import Mode, ParamStatus  # noqa: E402

CACHE = ROOT / ".cache" / "review_speed"
TARGETS_MS = {"open_ms": 300.0, "seek_ms": 50.0, "overview_ms": 100.0}
OVERVIEW_POINTS = 400
T0_NS = 1_790_000_000_000_000_000


def generate(path: Path, duration_s: float, loop_hz: int = 500, seed: int = 1) -> Path:
    """Write a recording of ``duration_s`` at ``loop_hz`` with the real Recorder."""
    path.parent.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(seed)
    frames = round(duration_s * loop_hz)
    dt_ns = 1_000_000_000 // loop_hz
    block = loop_hz  # one recorded second at a time
    params = Params.defaults()
    seq = 0

    def rx(message: object) -> Received:
        nonlocal seq
        seq = (seq + 1) & 0xFFFF
        return Received(seq=seq, message=message)  # type: ignore[arg-type]

    with Recorder(
        path, {"firmware_version": "1.2.3", "bench": "review_speed"}, overwrite=True
    ) as rec:
        rec.on_event(T0_NS, StationEvent("info", "link", "connected", "connected to bench"))
        rec.on_received(
            T0_NS, rx(Hello(1, 1, 2, 3, 0x1234ABCD, 0xDEADBEEF, loop_hz, 0, 1, 0, 2, 0))
        )
        rec.on_received(T0_NS, rx(ParamAck(1, ParamStatus.OK, 0xFF, params, 0xDEADBEEF)))
        enc = 0.0
        phase = 0.0
        for start in range(0, frames, block):
            n = min(block, frames - start)
            noise = rng.normal(
                0.0, 0.05, size=(n, 3)
            ).tolist()  # msgspec encodes floats, not np.float64
            second = start // loop_hz
            t_sec_ns = T0_NS + start * dt_ns
            if second and second % 60 == 0:
                rec.on_event(t_sec_ns, StationEvent("info", "sim", "push", "push 0.5 rad/s"))
            if second and second % 600 == 0:
                k = 29.6942 + (second // 600) % 3
                new = msgspec.structs.replace(params, k_phi=k)
                rec.on_received(t_sec_ns, rx(ParamAck(2, ParamStatus.OK, 0xFF, new, second)))
            if second:
                rec.on_link_stats(
                    t_sec_ns,
                    LinkStats(
                        connected=True,
                        frames=start,
                        bytes=start * 62,
                        frames_per_s=float(loop_hz),
                        bytes_per_s=62.0 * loop_hz,
                        lost=second // 100,
                        crc_errors=0,
                        framing_errors=0,
                        latency_ms_p50=1.2,
                        latency_ms_p99=3.4,
                        clock_offset_us=0.0,
                        clock_drift_ppm=0.0,
                        reconnects=0,
                    ),
                )
                rec.on_received(
                    t_sec_ns,
                    rx(
                        Hello(
                            1, 1, 2, 3, 0x1234ABCD, 0xDEADBEEF, loop_hz, second * 1000, 1, 0, 3, 0
                        )
                    ),
                )
            for j in range(n):
                i = start + j
                t_ns = T0_NS + i * dt_ns
                t_s = i / loop_hz
                since_push = t_s % 60.0
                phi = 3.0 * math.exp(-since_push / 0.5) * math.cos(6.0 * since_push) + phase
                u = -0.3 * phi
                enc += u * 2.0
                nz = noise[j]
                rec.on_received(
                    t_ns,
                    rx(
                        Telemetry(
                            t_us=(i * (1_000_000 // loop_hz)) & 0xFFFFFFFF,
                            ax=int(nz[0] * 4000),
                            ay=0,
                            az=16384,
                            gx=0,
                            gy=int(nz[1] * 1000),
                            gz=0,
                            acc_angle_deg=phi + 4 * nz[0],
                            gyro_rate_dps=10 * nz[1],
                            kf_angle_deg=phi + nz[2],
                            kf_bias_dps=0.25,
                            enc_left=round(enc),
                            enc_right=round(enc),
                            u=u,
                            J=t_s * 0.1,
                            mode=int(Mode.ARMED),
                            fault=0,
                            loop_us=900,
                            overruns=0,
                            tx_dropped=0,
                        )
                    ),
                )
                rec.on_truth(t_ns, SimTruth(t_s, phi, 0.0, enc * 1e-4, 0.0))
            rec.flush()  # one chunk per recorded second, as live
            if second % 300 == 0:
                print(f"  generated {second / 60:.0f} min", file=sys.stderr, flush=True)
    return path


def measure(path: Path, *, repeats: int = 5, seeks: int = 20, seed: int = 2) -> dict[str, float]:
    """The three review timings (median ms) plus maxima and a cold 10 s window."""
    opens: list[float] = []
    for _ in range(repeats):
        t = time.perf_counter()
        with open_review(path) as review:
            summary = review.summary()
            opens.append((time.perf_counter() - t) * 1e3)
            assert summary.message_count > 0
            assert review.overview is not None and not review.overview.rebuilt
    rnd = random.Random(seed)
    seek: list[float] = []
    overview: list[float] = []
    window: list[float] = []
    with open_review(path) as review:
        duration = review.duration_s
        for _ in range(seeks):
            t_s = rnd.uniform(0.0, duration)
            t = time.perf_counter()
            frame = review.frame_at(t_s)
            seek.append((time.perf_counter() - t) * 1e3)
            assert frame.found and abs(frame.t_s - t_s) < 0.01
        for _ in range(repeats):
            t = time.perf_counter()
            assert review.overview is not None
            s = overview_series(review.overview, review.overview_offset_s(), duration)
            minmax_envelope(s.t_s, (s.angle_min_deg, s.angle_max_deg, s.j_last), OVERVIEW_POINTS)
            minmax_envelope(
                s.link_t_s, (s.frames_per_s, s.lost_per_s, s.latency_p99_ms), OVERVIEW_POINTS
            )
            overview.append((time.perf_counter() - t) * 1e3)
        for _ in range(3):
            t_s = rnd.uniform(5.0, max(5.0, duration - 5.0))
            t = time.perf_counter()
            w = review.window(t_s - 5.0, t_s + 5.0)
            window.append((time.perf_counter() - t) * 1e3)
            assert w.size > 0
    return {
        "open_ms": statistics.median(opens),
        "open_ms_max": max(opens),
        "seek_ms": statistics.median(seek),
        "seek_ms_max": max(seek),
        "overview_ms": statistics.median(overview),
        "overview_ms_max": max(overview),
        "window_ms": statistics.median(window),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--hours", type=float, default=1.0)
    parser.add_argument("--regenerate", action="store_true")
    args = parser.parse_args()
    path = CACHE / f"session-{args.hours:g}h-500hz.mcap"
    if args.regenerate or not path.exists():
        print(f"generating {path} ({args.hours:g} h at 500 Hz) ...", file=sys.stderr)
        t = time.perf_counter()
        generate(path, args.hours * 3600.0)
        print(f"  done in {time.perf_counter() - t:.0f} s", file=sys.stderr)
    size_mb = path.stat().st_size / 1e6
    with open_review(path) as review:
        print(
            f"file {path}: {size_mb:.0f} MB, {review.recording.message_count} messages, "
            f"{review.duration_s:.0f} s"
        )
    m = measure(path)
    print(
        f"max: open {m['open_ms_max']:.1f} ms, seek {m['seek_ms_max']:.1f} ms, "
        f"overview {m['overview_ms_max']:.1f} ms; cold 10 s window {m['window_ms']:.0f} ms"
    )
    for key, target in TARGETS_MS.items():
        print(f"{key}={m[key]:.1f} (target <= {target:g}, ratio {m[key] / target:.2f})")


if __name__ == "__main__":
    main()
