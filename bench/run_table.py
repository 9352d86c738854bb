"""Run every benchmark in bench/ with modest sizes and print one table of the headline figures.

Each script prints ``key=value`` lines (its last lines); this runner collects
them, runs the scripts one after the other (never in parallel: the machine has
2 cores and each figure is a ratio measured inside its own script's run), and
prints one row per figure with its target and pass/fail. A script that fails
gives FAIL rows with the reason instead of stopping the table. The exit code is
the number of failed rows (0: all pass).

Usage: ``bench/run [--quick] [--markdown]`` (``--quick``: smaller sizes, ~2 min).
"""

# ruff: noqa: E501  (the BENCHES and ROWS tables read best one entry per line)
from __future__ import annotations

import argparse
import datetime
import os
import platform
import re
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PYTHON = str(ROOT / ".venv" / "bin" / "python")
_KV = re.compile(r"^([a-z][a-z0-9_]*)=([-+0-9.eE]+|nan|inf)\b", re.MULTILINE)


@dataclass(frozen=True)
class Bench:
    script: str
    args: tuple[str, ...]
    quick_args: tuple[str, ...]
    timeout_s: float


BENCHES = (
    Bench("protocol_decode.py", ("--frames", "100000", "--rounds", "3"), ("--frames", "40000", "--rounds", "3"), 300),
    Bench("record_overhead.py", ("--seconds", "6", "--repeat", "5", "--size-seconds", "60"), ("--seconds", "3", "--repeat", "3", "--size-seconds", "20"), 300),
    Bench("firmware_cycles.py", ("--seconds", "3",), ("--seconds", "2",), 400),
    Bench("sim_speed.py", ("--seconds", "5",), ("--seconds", "3",), 300),
    Bench("link_latency.py", ("--target", "sim", "--seconds", "4", "--sets", "150"), ("--target", "sim", "--seconds", "3", "--sets", "80"), 300),
    Bench("review_speed.py", ("--hours", "1",), ("--hours", "1",), 900),
    Bench("station_cpu.py", ("--seconds", "10",), ("--seconds", "6",), 200),
)  # fmt: skip


@dataclass(frozen=True)
class Row:
    label: str
    script: str
    key: str
    unit: str  # "x", "%", "ms", "MB/h"
    target: float
    better: str  # "higher" or "lower"
    scale: float = 1.0
    note: str = ""


ROWS = (
    Row("decode, StreamDecoder vs pymavlink (4 KiB)", "protocol_decode.py", "decode_ratio_vs_pymavlink", "x", 12.0, "higher"),
    Row("decode, numpy batch vs pymavlink", "protocol_decode.py", "batch_ratio_vs_pymavlink", "x", 40.0, "higher"),
    Row("recorder vs bare mcap Writer (CPU)", "record_overhead.py", "record_ratio_vs_bare_writer", "x", 1.3, "lower"),
    Row("recording size, 500 Hz, every topic", "record_overhead.py", "record_mb_per_hour", "MB/h", 120.0, "lower"),
    Row("firmware loop, share of the 2 ms period", "firmware_cycles.py", "loop_share_of_period", "%", 50.0, "lower", 100.0),
    Row("firmware loop, 4-state worst case (q_xdot > 0)", "firmware_cycles.py", "loop_share_of_period_4state", "%", 50.0, "lower", 100.0),
    Row("sim in real time, CPU s per simulated s", "sim_speed.py", "sim_realtime_cpu_share", "%", 50.0, "lower", 100.0),
    Row("sim free running, x real time", "sim_speed.py", "free_running_factor", "x", 2.0, "higher"),
    Row("telemetry bytes vs 1 Mbaud line", "-", "telemetry_line_share", "%", 50.0, "lower", 100.0, "from the spec"),
    Row("frame -> session latency p99 (sim)", "link_latency.py", "sim_frame_to_session_ms_p99", "ms", 10.0, "lower", 1.0, "target: proof's"),
    Row("gain round trip PARAM_SET->ACK p99 (sim)", "link_latency.py", "sim_param_ack_rtt_ms_p99", "ms", 100.0, "lower", 1.0, "target: proof's"),
    Row("review: open + summary, 1 h file", "review_speed.py", "open_ms", "ms", 300.0, "lower"),
    Row("review: seek", "review_speed.py", "seek_ms", "ms", 50.0, "lower"),
    Row("review: overview plots", "review_speed.py", "overview_ms", "ms", 100.0, "lower"),
    Row("station CPU, ui at 500 Hz + 1 client", "station_cpu.py", "station_cpu_percent", "%", 30.0, "lower"),
)  # fmt: skip


def run_bench(bench: Bench, quick: bool) -> tuple[dict[str, float], str, float]:
    """Its figures, a failure reason ("" when it ran) and the wall time."""
    args = bench.quick_args if quick else bench.args
    cmd = ["nice", "-n", "5", PYTHON, str(ROOT / "bench" / bench.script), *args]
    print(f"running {' '.join(cmd[3:])} ...", file=sys.stderr, flush=True)
    t0 = time.monotonic()
    try:
        done = subprocess.run(
            cmd,
            cwd=ROOT,
            capture_output=True,
            text=True,
            timeout=bench.timeout_s,
            check=False,
        )
    except subprocess.TimeoutExpired:
        return {}, f"timed out after {bench.timeout_s:g} s", time.monotonic() - t0
    wall = time.monotonic() - t0
    out = done.stdout
    figures = {k: float(v) for k, v in _KV.findall(out)}
    if done.returncode != 0:
        tail = (done.stderr or out).strip().splitlines()
        last = tail[-1] if tail else "?"
        return figures, f"exit {done.returncode}: {last[:70]}", wall
    return figures, "", wall


def telemetry_line_share() -> float:
    from protocol.codec import encode
    from protocol.messages import Params, Telemetry

    zero = Telemetry(0, 0, 0, 0, 0, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0.0, 0.0, 0, 0, 0, 0, 0)
    frame = encode(zero, 0)
    loop_hz = Params.defaults().loop_hz
    return len(frame) * loop_hz / (1_000_000 / 10)  # 8N1: 10 bit times a byte


def fmt(value: float, unit: str) -> str:
    if unit == "x":
        return f"{value:.2f}x"
    if unit == "%":
        return f"{value:.1f} %"
    if unit == "MB/h":
        return f"{value:.0f} MB/h"
    return f"{value:.2f} ms"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="smaller sizes")
    parser.add_argument("--markdown", action="store_true", help="a Markdown table")
    parser.add_argument("--only", nargs="*", help="run only these scripts")
    args = parser.parse_args()
    sys.path.insert(0, str(ROOT))
    figures: dict[str, dict[str, float]] = {}
    errors: dict[str, str] = {}
    walls: dict[str, float] = {}
    for bench in BENCHES:
        if args.only and bench.script not in args.only:
            continue
        figures[bench.script], errors[bench.script], walls[bench.script] = run_bench(
            bench, args.quick
        )
    figures["-"] = {"telemetry_line_share": telemetry_line_share()}
    errors["-"] = ""
    rows, failed = table_rows(figures, errors)
    print_table(rows, quick=args.quick, markdown=args.markdown)
    print(f"{len(rows) - failed}/{len(rows)} pass; benchmarks took {sum(walls.values()):.0f} s")
    return failed


def table_rows(
    figures: dict[str, dict[str, float]], errors: dict[str, str]
) -> tuple[list[tuple[str, ...]], int]:
    """One row per figure that was measured (or failed), and the number of failures."""
    rows: list[tuple[str, ...]] = []
    failed = 0
    for row in ROWS:
        if row.script not in figures:
            continue
        value = figures[row.script].get(row.key)
        op = ">=" if row.better == "higher" else "<="
        target = f"{op} {fmt(row.target, row.unit)}"
        source = row.script if row.script != "-" else row.note
        if row.note and row.script != "-":
            source += f" ({row.note})"
        if value is None:
            failed += 1
            reason = errors[row.script] or f"no {row.key}= line"
            rows.append((row.label, "-", target, f"FAIL ({reason})", source))
            continue
        v = value * row.scale
        ok = v >= row.target if row.better == "higher" else v <= row.target
        failed += not ok
        if row.unit == "ms":
            measured = f"{fmt(v, 'ms')} ({v / row.target * 100:.0f} % of target)"
        else:
            measured = fmt(v, row.unit)
        rows.append((row.label, measured, target, "pass" if ok else "FAIL", source))
    return rows, failed


def print_table(rows: list[tuple[str, ...]], *, quick: bool, markdown: bool) -> None:
    header = ("figure", "measured", "target", "result", "source")
    stamp = datetime.datetime.now(datetime.UTC).strftime("%Y-%m-%d %H:%M UTC")
    machine = (
        f"{platform.node()}, {os.cpu_count()} cores, {platform.processor() or platform.machine()}, "
        f"Python {platform.python_version()}, load {os.getloadavg()[0]:.1f}"
    )
    print(f"bench/run{' --quick' if quick else ''}: {stamp}; {machine}")
    if markdown:
        print("| " + " | ".join(header) + " |")
        print("|" + "---|" * len(header))
        for r in rows:
            print("| " + " | ".join(r) + " |")
    else:
        widths = [max(len(h), *(len(r[i]) for r in rows)) for i, h in enumerate(header)]
        print("  ".join(h.ljust(w) for h, w in zip(header, widths, strict=True)))
        print("  ".join("-" * w for w in widths))
        for r in rows:
            print("  ".join(c.ljust(w) for c, w in zip(r, widths, strict=True)))


if __name__ == "__main__":
    sys.exit(main())
