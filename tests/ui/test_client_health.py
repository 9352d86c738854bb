"""The pages' own lag reports: parsing (any client can send anything) and the worst lag."""

from __future__ import annotations

import json

import pytest

from groundstation.ui.client_health import REPORT_S, ClientHealth, parse_report


def report(late_ms: float = 0.0, fps: float = 60.0, hidden: bool = False) -> str:
    return json.dumps({"seq": 1, "late_ms": late_ms, "fps": fps, "hidden": hidden})


class Clock:
    def __init__(self) -> None:
        self.t = 100.0

    def __call__(self) -> float:
        return self.t


def test_a_report_parses_to_lateness_fps_and_visibility() -> None:
    assert parse_report(report(12.5, 58.0)) == (12.5, 58.0, False)
    assert parse_report(report(0.0, 0.0, hidden=True)) == (0.0, 0.0, True)


@pytest.mark.parametrize(
    "value",
    [
        1e9,
        True,
        None,
        "",
        "not json",
        "[1, 2]",
        json.dumps({"late_ms": "x", "fps": 1, "hidden": False}),
        json.dumps({"late_ms": -1, "fps": 1, "hidden": False}),
        json.dumps({"late_ms": 1, "fps": 1, "hidden": "no"}),
        '{"late_ms": NaN, "fps": 1, "hidden": false}',
        '{"late_ms": 1, "fps": Infinity, "hidden": false}',
        report() + " " * 300,
    ],
)
def test_anything_else_is_ignored(value: object) -> None:
    assert parse_report(value) is None
    health = ClientHealth()
    health.observe(1, value)
    assert health.reports() == {}


def test_the_worst_page_sets_the_lag() -> None:
    clock = Clock()
    health = ClientHealth(clock)
    assert health.lag_s(clock.t) == 0.0  # nobody reported: nothing to wait for
    health.observe(1, report(20.0))
    health.observe(2, report(400.0, fps=3.0))
    assert health.lag_s(clock.t) == pytest.approx(0.4)
    health.forget(2)
    assert health.lag_s(clock.t) == pytest.approx(0.02)


def test_a_page_that_went_silent_is_behind_by_its_silence() -> None:
    clock = Clock()
    health = ClientHealth(clock)
    health.observe(1, report(0.0))
    assert health.lag_s(clock.t + 2 * REPORT_S) == 0.0  # one report may be late
    assert health.lag_s(clock.t + 2 * REPORT_S + 3.0) == pytest.approx(3.0)


def test_a_background_tab_is_not_waited_for() -> None:
    clock = Clock()
    health = ClientHealth(clock)
    health.observe(1, report(900.0, fps=0.0, hidden=True))
    assert health.lag_s(clock.t + 60.0) == 0.0
    health.observe(1, report(300.0))  # back in front, and slow
    assert health.lag_s(clock.t) == pytest.approx(0.3)
