"""A hostile page in a process of its own: it floods one slider with valid values.

``python -m tests.proof.flood URL LABEL RATE_HZ SECONDS LO HI`` connects like a
page, prints ``ready`` once it holds the slider, waits for a line on stdin,
then sends values from LO to HI (cycling) at RATE_HZ for SECONDS and prints
how many it sent. In its own process it takes no CPU time from the station's
interpreter, as a client on another machine would not.
"""

from __future__ import annotations

import sys
import time

from tests.proof.wsclient import WsClient


def main(argv: list[str]) -> int:
    url, label = argv[0], argv[1]
    rate_hz, seconds, lo, hi = (float(x) for x in argv[2:6])
    client = WsClient(url)
    try:
        deadline = time.monotonic() + 60.0
        uuid = None
        while uuid is None and time.monotonic() < deadline:
            uuid = client.uuid_of(label)
            time.sleep(0.05)
        if uuid is None:
            sys.stdout.write(f"no widget {label!r}\n")
            return 1
        sys.stdout.write("ready\n")
        sys.stdout.flush()
        sys.stdin.readline()
        period_s = 1.0 / rate_hz
        steps = 300
        sent = 0
        start = next_s = time.monotonic()
        while time.monotonic() - start < seconds:
            client.send_update(uuid, lo + (hi - lo) * (sent % steps) / steps)
            sent += 1
            next_s += period_s
            time.sleep(max(0.0, next_s - time.monotonic()))
        sys.stdout.write(f"sent {sent} in {time.monotonic() - start:.2f} s\n")
        sys.stdout.flush()
    finally:
        client.close()
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
