"""The runaway's early warning and the applied force, in a real headless Chromium.

The station (session, UI, web server) is the real one; the robot is a pty peer
that plays a robot rolling away once armed: its wheels speed up from 0 to
``TOP_SPEED_MPS`` (beyond the robot's runaway limit) and its loop time climbs
from 45 % to 95 % of the period over ``RAMP_S``, the way the issue's robot did
over a minute. The page's status line must turn both numbers amber and then
red, in that order, and the Log must say once why each turned red. Before
that, in READY, the status line shows the force the motors get (0) and says
that the law's output is not applied.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import msgspec
import pytest

from groundstation.link.pty_robot import PtyRobot
from groundstation.ui.run import LiveStation, StationOptions
from protocol.messages import Telemetry
from protocol.spec import Command, Mode
from tests.ui.conftest import open_page, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.slow, pytest.mark.timeout(420)]

RAMP_S = 12.0
TOP_SPEED_MPS = 3.0
LAW_U_N = -2.6
PERIOD_US = 2000  # the peer's HELLO says 500 Hz


class RunawayRobot(PtyRobot):
    """A pty robot whose wheels and loop time ramp up while it is ARMED."""

    def __init__(self, port_path: Path) -> None:
        super().__init__(port_path, telemetry_hz=200.0)
        self._armed_at_s: float | None = None
        self._last_s = 0.0
        self._x_m = 0.0

    def _telemetry(self) -> Telemetry:  # called by the peer's thread, under its lock
        frame = super()._telemetry()
        now_s = time.monotonic()
        ramp = 0.0
        if self.mode == Mode.ARMED:
            if self._armed_at_s is None:
                self._armed_at_s = now_s
                self._last_s = now_s
            ramp = min(1.0, (now_s - self._armed_at_s) / RAMP_S)
            self._x_m -= TOP_SPEED_MPS * ramp * (now_s - self._last_s)  # rolling backward
            self._last_s = now_s
        else:
            self._armed_at_s = None
        counts = round(
            self._x_m / (2.0 * math.pi * self.params.wheel_radius_m) * self.params.enc_cpr
        )
        return msgspec.structs.replace(
            frame,
            enc_left=counts,
            enc_right=counts,
            u=LAW_U_N,
            loop_us=round(PERIOD_US * (0.45 + 0.50 * ramp)),
        )


@pytest.fixture
def runaway_station(tmp_path: Path) -> Iterator[tuple[LiveStation, RunawayRobot]]:
    robot = RunawayRobot(tmp_path / "ttyROBOT")
    robot.start()
    try:
        with LiveStation(
            StationOptions(
                serial=str(robot.port_path), http_port=0, recordings_dir=tmp_path / "recordings"
            )
        ) as station:
            yield station, robot
    finally:
        robot.stop()


LEVELS_JS = """() => {
  const level = (kind) => {
    const el = document.querySelector(`[data-watch="${kind}"]`);
    return el ? el.getAttribute("data-level") : null;
  };
  return {loop: level("loop"), speed: level("speed"), text: document.body.innerText};
}"""


def test_loop_time_and_wheel_speed_turn_amber_then_red_and_the_log_says_why(
    browser: Any, runaway_station: Any
) -> None:
    station, robot = runaway_station
    assert station.address is not None
    page = open_page(browser, station.address.url)
    wait_for(lambda: station.session.snapshot().mode == Mode.READY, 30, "READY")
    # READY: the motors are off, whatever the law computes.
    wait_for(
        lambda: (
            "u: +0.00 N applied (motors off; the law computes -2.60 N)"
            in page.evaluate("document.body.innerText")
        ),
        60,
        "the applied force in READY",
    )
    page.get_by_text("Log", exact=True).click()  # the folder opens: its lines are in the page
    start = page.evaluate(LEVELS_JS)
    assert (start["loop"], start["speed"]) == ("ok", "ok"), start
    station.controller.command(Command.ARM)
    wait_for(lambda: station.session.snapshot().mode == Mode.ARMED, 10, "ARMED")
    seen: dict[str, list[tuple[float, str]]] = {"loop": [], "speed": []}
    t0 = time.monotonic()
    text = ""
    while time.monotonic() - t0 < 120:
        state = page.evaluate(LEVELS_JS)
        text = state["text"]
        for kind, changes in seen.items():
            level = state[kind]
            if level is not None and (not changes or changes[-1][1] != level):
                changes.append((time.monotonic() - t0, level))
        if (
            all(s and s[-1][1] == "red" for s in seen.values())
            and text.count("runaway warning") >= 2
        ):
            break
        time.sleep(0.1)
    for kind, changes in seen.items():
        levels = [level for _, level in changes]
        assert levels in (["ok", "amber", "red"], ["amber", "red"]), (kind, changes)
    assert "u: " in text and "N applied" in text and "motors off" not in text
    # The Log: one line each, saying why.
    assert text.count("runaway warning: the loop takes") == 1, text
    assert text.count("runaway warning: the wheels turn at") == 1, text
    assert "FAULT OVERRUN" in text and "FAULT RUNAWAY" in text
    # Red is said before the wheels reach the robot's runaway limit.
    said = re.search(r"the wheels turn at ([0-9.]+) m/s", text)
    assert said is not None
    assert float(said.group(1)) < robot.params.wheel_speed_max_mps, said.group(0)
    page.close()
