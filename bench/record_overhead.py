"""The Recorder against a bare mcap Writer writing the same messages, in the same run.

Both write the same topic payloads (the messages the Recorder produced for a
synthetic session at 500 Hz with /sim/truth: ~1550 messages per second of
session) into a zstd-chunked file of the same chunk size:

- recorder: ``Recorder`` fed the session's listener calls (protocol messages
  -> topic Structs -> msgspec JSON -> Writer, plus the overview, the /tf
  decimation, locking and the 1 s flush thread), then ``close()``.
- bare: ``Writer.add_message`` for each payload, JSON-encoded at write time
  with msgspec from already-converted dicts, then ``finish()``.

CPU time of the process (``time.process_time``, so the recorder's flush
thread counts), best of ``--repeat`` alternating runs. The size of a recording
is measured on a ``--size-seconds`` session of its own (a short one would
count the summary and the overview attachment as if they grew with time).
The last lines are ``record_ratio_vs_bare_writer=<float>`` (target <= 1.3)
and ``record_mb_per_hour=<float>`` (500 Hz, every topic; target <= 120).

usage: python bench/record_overhead.py [--seconds 10] [--repeat 9] [--size-seconds 30]
"""

from __future__ import annotations

import argparse
import json
import tempfile
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import msgspec
from mcap.reader import make_reader
from mcap.writer import CompressionType, IndexType, Writer

from groundstation.record import Recorder
from groundstation.record._schemas import TOPICS
from groundstation.record.recorder import CHUNK_SIZE_BYTES
from groundstation.record.synthetic import SessionItem, SyntheticSession, play

_KINDS = ("received", "event", "link", "truth")


def run_recorder(items: list[SessionItem], path: Path) -> float:
    path.unlink(missing_ok=True)
    # The session's dispatch is not the recorder's cost: resolve it before timing.
    calls = [(_KINDS.index(item.kind), item.t_ns, item.payload) for item in items]
    start = time.process_time()
    with Recorder(path, {"firmware_version": "bench"}) as recorder:
        # One entry per kind, each taking its own payload type: typed loosely on purpose.
        methods: tuple[Callable[[int, Any], None], ...] = (
            recorder.on_received,
            recorder.on_event,
            recorder.on_link_stats,
            recorder.on_truth,
        )
        for kind, t_ns, payload in calls:
            methods[kind](t_ns, payload)
    return time.process_time() - start


def run_bare(messages: list[tuple[str, int, object]], path: Path) -> float:
    encode = msgspec.json.Encoder().encode
    start = time.process_time()
    with path.open("wb") as f:
        writer = Writer(
            f,
            chunk_size=CHUNK_SIZE_BYTES,
            compression=CompressionType.ZSTD,
            index_types=IndexType.ALL,
        )
        writer.start()
        channels = {}
        for spec in TOPICS:
            schema_id = writer.register_schema(spec.schema_name, "jsonschema", spec.schema)
            channels[spec.topic] = writer.register_channel(spec.topic, "json", schema_id)
        for topic, t_ns, data in messages:
            writer.add_message(channels[topic], t_ns, encode(data), t_ns)
        writer.finish()  # type: ignore[no-untyped-call]  # mcap 1.6 leaves it unannotated
    return time.process_time() - start


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=10.0, help="session length (s)")
    parser.add_argument("--repeat", type=int, default=9, help="alternating runs; best counts")
    parser.add_argument(
        "--size-seconds", type=float, default=30.0, help="session length for the size (s)"
    )
    args = parser.parse_args()

    items = list(SyntheticSession(duration_s=args.seconds, push_s=(args.seconds / 2,)).items())
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        with Recorder(folder / "warm.mcap") as recorder:
            play(recorder, iter(items))
        with (folder / "warm.mcap").open("rb") as f:
            messages = [
                (channel.topic, message.log_time, json.loads(message.data))
                for _s, channel, message in make_reader(f).iter_messages(log_time_order=False)
            ]
        recorder_s: list[float] = []
        bare_s: list[float] = []
        for _ in range(args.repeat):
            recorder_s.append(run_recorder(items, folder / "rec.mcap"))
            bare_s.append(run_bare(messages, folder / "bare.mcap"))
        size_rec = (folder / "rec.mcap").stat().st_size
        size_bare = (folder / "bare.mcap").stat().st_size
        long = SyntheticSession(duration_s=args.size_seconds, push_s=(args.size_seconds / 2,))
        with Recorder(folder / "size.mcap") as recorder:
            play(recorder, long.items())
        mb_per_hour = (folder / "size.mcap").stat().st_size / args.size_seconds * 3600 / 1e6
    best_rec, best_bare = min(recorder_s), min(bare_s)
    n = len(messages)
    print(f"session: {args.seconds:g} s, {len(items)} listener calls, {n} messages written")
    for name, best, size in (("recorder", best_rec, size_rec), ("bare", best_bare, size_bare)):
        print(f"{name:9s} best {best:.3f} s CPU ({best / n * 1e6:.1f} us/message), {size} B")
    print(f"recorder CPU per second of session: {best_rec / args.seconds * 100:.1f} % of a core")
    print(f"record_ratio_vs_bare_writer={best_rec / best_bare:.3f}")
    print(f"record_mb_per_hour={mb_per_hour:.1f}")


if __name__ == "__main__":
    main()
