"""Soak: the live station (simulated robot, session, recorder, UI) with a browser open and
random valid gain pushes every few seconds. Zero lost frames, every push acked, memory flat.

``PROOF_SOAK_S`` sets the length (default 100 s in CI; the documented long run is
1800 s, see README.md). Memory: the station runs in this process, so Python's
traced memory (``tracemalloc``, which also counts numpy's buffers at their full
size when allocated) must not grow over the second half of the run. RSS is
sampled too; its slope is only asserted on runs of at least 240 s, measured
after 150 s: until then the session's 65536-frame ring buffer (allocated
zeroed, its pages committed as it fills, ~131 s at 500 Hz) grows RSS by design.
"""

from __future__ import annotations

import os
import random
import time
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from groundstation.ui.run import LiveStation, StationOptions

from .helpers import Keeper, read_recording, seq_runs, wait_until

pytestmark = [pytest.mark.slow, pytest.mark.sim, pytest.mark.browser]

SOAK_S = float(os.environ.get("PROOF_SOAK_S", "100"))
PUSH_EVERY_S = 3.0
CHROMIUM_ARGS = [
    "--headless=new",
    "--no-sandbox",
    "--use-gl=angle",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
]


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


def test_soak_with_browser_and_gain_pushes(tmp_path: Path) -> None:
    from playwright.sync_api import sync_playwright

    tracemalloc.start()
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
        keeper = Keeper()
        session.add_listener(keeper)
        with sync_playwright() as p:
            browser = p.chromium.launch(executable_path="/usr/bin/chromium", args=CHROMIUM_ARGS)
            page = browser.new_page(viewport={"width": 1400, "height": 900})
            page.set_default_timeout(90_000)
            page.goto(station.address.url)
            page.get_by_role("button", name="Apply", exact=True).wait_for()
            wait_until(lambda: session.params_state().applied is not None, 10.0, "params")
            base = session.params_state().applied
            assert base is not None
            t0 = time.monotonic()
            next_push = t0
            while (now := time.monotonic()) - t0 < SOAK_S:
                if now >= next_push:
                    k_phi = base.k_phi * rng.uniform(0.85, 1.25)
                    k_phidot = base.k_phidot * rng.uniform(0.85, 1.25)
                    result = session.set_gains([0.0, 0.0, k_phi, k_phidot])
                    pushes.append(result)
                    assert result.ok, f"push {len(pushes)}: {result.outcome} {result.reason}"
                    next_push = now + PUSH_EVERY_S
                traced.append((now - t0, tracemalloc.get_traced_memory()[0] / 2**20))
                rss.append((now - t0, rss_mb()))
                time.sleep(1.0)
            assert page.get_by_role("button", name="Apply", exact=True).is_visible()
            browser.close()
        stats = session.link_stats()
        assert stats.lost == 0
        assert stats.crc_errors == 0
        assert stats.framing_errors == 0
        assert stats.reconnects == 0
    finally:
        station.close()
        tracemalloc.stop()

    assert len(pushes) >= int(SOAK_S / PUSH_EVERY_S) - 1
    assert all(r.round_trip_s is not None for r in pushes)
    half = [s for s in traced if s[0] >= SOAK_S / 2]
    traced_slope = slope_per_min(half)
    assert traced_slope < 1.0, f"Python memory grows {traced_slope:.2f} MiB/min"
    if SOAK_S >= 240:
        late = [s for s in rss if s[0] >= 150]
        rss_slope = slope_per_min(late)
        assert rss_slope < 1.0, f"RSS grows {rss_slope:.2f} MiB/min after the ring filled"
    # No frame lost on the wire: every seq number arrived, whatever the message type.
    with keeper.lock:
        every = [r.seq for _, r in keeper.frames]
    assert len(seq_runs(every)) == 1
    # The recording holds every TELEMETRY frame the session delivered, in order.
    files = list(record_dir.glob("*.mcap"))
    assert len(files) == 1
    rec = read_recording(files[0])
    recorded = [m["seq"] for _, m in rec["/telemetry"]]
    delivered = [seq for seq, _ in keeper.telemetry()]
    assert len(delivered) > 100 * SOAK_S
    assert recorded[-len(delivered) :] == delivered
    params = rec.get("/params", [])
    assert len(params) >= len(pushes)  # every applied set was recorded
