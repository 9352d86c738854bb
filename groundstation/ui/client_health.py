"""How far behind each browser is, as the browser itself reports it.

The websocket's send queue cannot show a slow page: viser's client takes
every message off the socket at once and applies them frame by frame, so a
browser whose renderer is saturated (software WebGL, a busy laptop) reads
as zero lag while its plots fall seconds behind. Each page therefore runs
a few lines of JavaScript that time its own main thread (how late a 100 ms
timer fires) and its frames, and report twice a second through a hidden
per-client text field. A page that stops reporting is behind by the
silence itself. A client that never reported (a script, not a browser) and
a page in a background tab (whose timers the browser throttles on purpose)
are not waited for.

The plots are shared, so a report slows them for every browser: only a
client that may control the robot is given the field (a read-only station
builds it for nobody, and a read-only viewer's page is simply not waited
for), and a report names no other client than the one that sent it.
"""

from __future__ import annotations

import json
import math
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import viser
from viser import _messages

REPORT_S = 0.5
_PROBE_JS = """
(() => {
  const uuid = "%UUID%";
  const tickMs = 100, reportMs = %REPORT_MS%;
  let expected = performance.now() + tickMs, worst = 0, frames = 0, seq = 0;
  let since = performance.now();
  const frame = () => { frames++; requestAnimationFrame(frame); };
  requestAnimationFrame(frame);
  const report = (now) => {
    const m = window.__viserMutable;
    if (m) m.sendMessage({type: "GuiUpdateMessage", uuid: uuid, updates: {value:
      JSON.stringify({seq: ++seq, late_ms: document.hidden ? 0 : worst,
                      fps: frames * 1000 / Math.max(1, now - since), hidden: document.hidden})}});
    worst = 0; frames = 0; since = now;
  };
  setInterval(() => {
    const now = performance.now();
    worst = Math.max(worst, now - expected);
    expected = now + tickMs;
    if (now - since >= reportMs) report(now);
  }, tickMs);
  document.addEventListener("visibilitychange", () => {
    const now = performance.now();
    expected = now + tickMs; worst = 0;
    report(now);
  });
})();
"""


@dataclass(frozen=True, slots=True)
class HealthReport:
    """One page's last report."""

    received_s: float
    late_ms: float
    fps: float
    hidden: bool


def parse_report(value: object) -> tuple[float, float, bool] | None:
    """``(late_ms, fps, hidden)`` from a report string, or None for anything else."""
    if not isinstance(value, str) or len(value) > 200:
        return None
    try:
        data = json.loads(value)
        late_ms, fps, hidden = float(data["late_ms"]), float(data["fps"]), data["hidden"]
    except (ValueError, TypeError, KeyError):
        return None
    if not (math.isfinite(late_ms) and math.isfinite(fps)) or late_ms < 0 or fps < 0:
        return None
    if not isinstance(hidden, bool):
        return None
    return late_ms, fps, hidden


class ClientHealth:
    """The browsers' own lag reports; :meth:`lag_s` is the worst of them.

    Parameters
    ----------
    clock : callable
        Monotonic seconds (the UI loop's clock).
    enabled : bool
        False (a read-only station): no client gets the field, no report counts.

    """

    def __init__(
        self, clock: Callable[[], float] = time.monotonic, *, enabled: bool = True
    ) -> None:
        self._clock = clock
        self.enabled = enabled
        self._reports: dict[int, HealthReport] = {}
        self._lock = threading.Lock()

    def attach(self, client: viser.ClientHandle) -> None:
        """Give ``client`` its hidden report field and the probe that fills it (if enabled)."""
        if not self.enabled:
            return
        field = client.gui.add_text("client health", initial_value="", visible=False)
        client_id = client.client_id

        @field.on_update
        def _(_event: viser.GuiEvent[Any]) -> None:
            self.observe(client_id, field.value)

        source = _PROBE_JS.replace("%UUID%", field._impl.uuid).replace(
            "%REPORT_MS%", str(int(REPORT_S * 1000))
        )
        # The documented way to run a script in one page has no public API in
        # viser 1.1.1; this is the message its own plotly support sends.
        client.gui._websock_interface.queue_message(_messages.RunJavascriptMessage(source=source))

    def observe(self, client_id: int, value: object) -> None:
        """Take one report (malformed ones are ignored: any client can send anything)."""
        if not self.enabled:
            return
        parsed = parse_report(value)
        if parsed is None:
            return
        with self._lock:
            self._reports[client_id] = HealthReport(self._clock(), *parsed)

    def forget(self, client_id: int) -> None:
        """The client left."""
        with self._lock:
            self._reports.pop(client_id, None)

    def reports(self) -> dict[int, HealthReport]:
        """The last report of every page that has reported (tests, status)."""
        with self._lock:
            return dict(self._reports)

    def lag_s(self, now_s: float) -> float:
        """Worst visible page: its main thread's lateness, or how long it has been silent."""
        worst = 0.0
        for r in self.reports().values():
            if r.hidden:
                continue
            silent_s = max(0.0, now_s - r.received_s - 2 * REPORT_S)
            worst = max(worst, r.late_ms / 1000.0, silent_s)
        return worst
