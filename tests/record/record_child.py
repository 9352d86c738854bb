"""A recording process for the crash tests: plays a synthetic session in real time.

usage: python -m tests.record.record_child OUT.mcap
Prints ``ready`` once recording, then the log time of every 10th telemetry
frame it has handed to the recorder, so that the parent knows what was sent
before it killed the process.
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

from groundstation.record import Recorder, install_sigterm_handler
from groundstation.record.synthetic import SyntheticSession, play
from protocol.codec import Received
from protocol.messages import Telemetry


def main(out: Path) -> int:
    install_sigterm_handler()
    session = SyntheticSession(duration_s=120.0, push_s=(3.0,))
    start = time.monotonic()
    frames = 0
    try:
        with Recorder(out, {"firmware_version": "1.2.3"}) as recorder:
            sys.stdout.write("ready\n")
            sys.stdout.flush()
            batch = []
            for item in session.items():
                due_s = (item.t_ns - session.t0_ns) / 1e9
                lag = due_s - (time.monotonic() - start)
                if lag > 0.002:
                    play(recorder, iter(batch))
                    batch = []
                    time.sleep(lag)
                batch.append(item)
                if isinstance(item.payload, Received) and isinstance(
                    item.payload.message, Telemetry
                ):
                    frames += 1
                    if frames % 10 == 0:
                        play(recorder, iter(batch))
                        batch = []
                        sys.stdout.write(f"{item.t_ns}\n")
                        sys.stdout.flush()
    except KeyboardInterrupt:
        return 130
    return 0


if __name__ == "__main__":
    raise SystemExit(main(Path(sys.argv[1])))
