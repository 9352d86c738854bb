"""Soak: the live station (simulated robot, session, recorder, UI) with a browser open and
random valid gain pushes every few seconds. Zero lost frames, every push acked, memory flat.

``PROOF_SOAK_S`` sets the length (default 180 s in CI, the issue's 3-minute version;
the documented long run is 1800 s, see README.md). Memory: the station runs in this
process, so the number of live Python objects (``gc.get_objects``) must not grow over
the second half of the run (tracemalloc would be exact but slows the station 2-3x,
which a loaded CI host cannot afford). RSS is sampled too; its slope is asserted on
runs of at least 240 s, measured after 150 s: until then the session's
65536-frame ring buffer (allocated zeroed, its pages committed as it fills,
~131 s at 500 Hz) grows RSS by design.
"""

from __future__ import annotations

import gc
import os
import random
import time
from array import array
from pathlib import Path

import numpy as np
import pytest

from groundstation.ui.run import LiveStation, StationOptions
from protocol.codec import Received
from protocol.messages import ParamAck, Telemetry
from tests.ui.conftest import CHROMIUM_ARGS

from .helpers import read_recording, seq_runs, wait_until

pytestmark = [pytest.mark.slow, pytest.mark.sim, pytest.mark.browser]

SOAK_S = float(os.environ.get("PROOF_SOAK_S", "180"))
PUSH_EVERY_S = 3.0


class SeqLog:
    """A lean SessionListener: seq numbers in compact arrays (a soak must not measure its
    own bookkeeping as station memory), and the request ids of the PARAM_ACKs."""

    def __init__(self) -> None:
        self.every = array("H")
        self.telemetry = array("H")
        self.acked: set[int] = set()

    def on_received(self, t_ns: int, received: Received) -> None:
        self.every.append(received.seq)
        message = received.message
        if isinstance(message, Telemetry):
            self.telemetry.append(received.seq)
        elif isinstance(message, ParamAck):
            self.acked.add(message.request_id)

    def on_event(self, t_ns: int, event: object) -> None:
        pass

    def on_link_stats(self, t_ns: int, stats: object) -> None:
        pass

    def on_truth(self, t_ns: int, truth: object) -> None:
        pass


def rss_mb() -> float:
    with open("/proc/self/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) / 1024.0
    raise AssertionError("no VmRSS")


def slope_per_min(samples: list[tuple[float, float]]) -> float:
    t = np.array([s[0] for s in samples])
    y = np.array([s[1] for s in samples])
    return float(np.polyfit(t, y, 1)[0] * 60.0)


# viser warns when a handle of a client that has just gone is written (a loaded browser
# may drop its first websocket while its panel is being built); the station then builds
# the panel of the reconnected client. In production the warning is a log line; under
# filterwarnings=error it would abort that build in viser's thread pool.
@pytest.mark.filterwarnings("ignore:Queued a .* on a closed connection:UserWarning")
def test_soak_with_browser_and_gain_pushes(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    record_dir = tmp_path / "rec"
    station = LiveStation(
        StationOptions(http_port=0, record_dir=record_dir, recordings_dir=tmp_path / "r2")
    )
    rng = random.Random(8)
    pushes = []
    traced: list[tuple[float, float]] = []
    rss: list[tuple[float, float]] = []
    try:
        assert station.address is not None
        assert station.session is not None
        session = station.session
        keeper = SeqLog()
        session.add_listener(keeper)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.set_default_timeout(90_000)
            page.goto(station.address.url)
            # The browser's controls are built (server side) once its websocket is up.
            # Not waiting for them to be drawn: software rendering on a loaded 2-core
            # host took up to 140 s to show them (VISER-NOTES: it cannot keep up with
            # streaming plots); the page stays open and receives everything meanwhile.
            # (A loaded browser may drop its first websocket and reconnect: any client.)
            wait_until(
                lambda: any(station.app.panel(c) for c in station.server.get_clients()),
                120.0,
                "the browser's controls (server side)",
            )
            wait_until(lambda: session.params_state().applied is not None, 10.0, "params")
            base = session.params_state().applied
            assert base is not None
            t0 = time.monotonic()
            next_push = t0
            while (now := time.monotonic()) - t0 < SOAK_S:
                if now >= next_push:
                    k_phi = base.k_phi * rng.uniform(0.85, 1.25)
                    k_phidot = base.k_phidot * rng.uniform(0.85, 1.25)
                    # Wait for the future itself (ack, or "timeout" after every retry):
                    # on a loaded host the default wait can end before either.
                    result = session.set_gains([0.0, 0.0, k_phi, k_phidot], timeout_s=20.0)
                    pushes.append(result)
                    assert result.ok or result.outcome == "timeout", result.reason
                    assert result.request_id is not None
                    # Acked on the wire: a PARAM_ACK for this request (a late one counts:
                    # the session's 0.3 s retry timeout is wall time, see the report).
                    rid = result.request_id
                    wait_until(
                        lambda rid=rid: rid in keeper.acked,
                        10.0,
                        f"PARAM_ACK of push {len(pushes)}",
                    )
                    next_push = time.monotonic() + PUSH_EVERY_S
                if len(rss) % 5 == 0:
                    traced.append((now - t0, float(len(gc.get_objects()))))
                rss.append((now - t0, rss_mb()))
                time.sleep(1.0)
            assert station.server.get_clients(), "the browser disconnected"
            browser.close()
        stats = session.link_stats()
        assert stats.lost == 0
        assert stats.crc_errors == 0
        assert stats.framing_errors == 0
        assert stats.reconnects == 0
    finally:
        station.close()

    assert len(pushes) >= int(SOAK_S / (PUSH_EVERY_S + 1))  # + the wait for each ack
    late = [r for r in pushes if r.outcome == "timeout"]
    assert len(late) <= len(pushes) // 2, (
        f"{len(late)} of {len(pushes)} acks came after the retries"
    )
    half = [s for s in traced if s[0] >= SOAK_S / 2]
    objects_slope = slope_per_min(half)
    # A leak of one object per frame would be 30000/min.
    assert objects_slope < 5000, f"{objects_slope:.0f} more live Python objects a minute"
    if SOAK_S >= 240:
        late = [s for s in rss if s[0] >= 150]
        rss_slope = slope_per_min(late)
        assert rss_slope < 1.0, f"RSS grows {rss_slope:.2f} MiB/min after the ring filled"
    # No frame lost on the wire: every seq number arrived, whatever the message type.
    assert len(seq_runs(list(keeper.every))) == 1
    # The recording holds every TELEMETRY frame the session delivered, in order.
    files = list(record_dir.glob("*.mcap"))
    assert len(files) == 1
    rec = read_recording(files[0])
    recorded = [m["seq"] for _, m in rec["/telemetry"]]
    delivered = list(keeper.telemetry)
    assert len(delivered) > 100 * SOAK_S
    # The station stops recording before it closes the session: the last few frames
    # delivered may come after the file's end.
    n = len(delivered) - delivered[::-1].index(recorded[-1])
    assert recorded[-n:] == delivered[:n]
    assert len(delivered) - n < 500
    params = rec.get("/params", [])
    assert len(params) >= len(pushes)  # every applied set was recorded
