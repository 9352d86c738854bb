"""Each control's feedback in its own line, and typed characters a number box would drop.

A real viser server with the panel of one raw websocket client (what a page
sends), on the in-process test robot; the browser versions are in
``test_browser_tuning.py``.
"""

from __future__ import annotations

import json
from typing import Any

import pytest

from groundstation.ui.controller import Controller
from groundstation.ui.design_adapter import StationDesigner
from groundstation.ui.typing_guard import TypedRefusal, parse_refusal
from tests.ui.conftest import wait_for
from tests.ui.fakes import FakeRobot


@pytest.fixture
def page():
    """(panel, raw client, robot) of a live app on the test robot."""
    from groundstation.ui.app import LiveApp
    from groundstation.ui.live_model import LiveModel
    from groundstation.ui.server import start_server
    from tests.ui.rawclient import RawClient

    robot = FakeRobot()
    designer = StationDesigner()
    controller = Controller(robot, designer, sim=robot)
    model = LiveModel(capacity=256)
    robot.listeners += [model, controller]
    robot.step(1)
    server, address = start_server("127.0.0.1", 0)
    app = LiveApp(server, model, controller, designer=designer)
    app.start()
    raw = RawClient(address.url)
    try:
        clients = wait_for(server.get_clients, 30, "the raw client")
        panel: Any = wait_for(lambda: app.panel(next(iter(clients))), 30, "its controls")
        yield panel, raw, robot
    finally:
        raw.close()
        app.stop()
        server.stop()


def _uuid(g: Any) -> str:
    return str(g.handle._impl.uuid)


def test_each_refusal_is_said_in_the_line_of_its_own_group(page) -> None:
    panel, raw, robot = page
    raw.send_update(_uuid(panel.nudge_cm), 15.0)
    wait_for(lambda: "Nudge (cm) = 15 is outside -10..10" in panel.nudge_notice.content, 10, "")
    assert "kept 5" in panel.nudge_notice.content
    raw.send_update(_uuid(panel.push_size), 50.0)
    wait_for(lambda: "Push = 50 is outside -5..5" in panel.sim_text.content, 10, "push refused")
    raw.send_update(_uuid(panel.k1), 900.0)
    wait_for(lambda: "K1 = 900 is outside 0..500" in panel.k_notice.content, 10, "K1 refused")
    raw.send_update(_uuid(panel.kf_r), -1.0)
    wait_for(lambda: "R_measure = -1 is outside" in panel.kf_notice.content, 10, "kf refused")
    # None of them in the Tune tab's line.
    assert panel.notice.content == ""

    # Save answers in the Tune tab; a push's outcome is in the Simulation folder.
    raw.click(panel.save._impl.uuid)
    wait_for(lambda: "SAVE_PARAMS: OK" in panel.save_text.content, 10, "Save's ack in Tune")
    raw.click(panel.push._impl.uuid)
    wait_for(lambda: panel.sim_text.content == "simulation: push 1 done", 10, "push done")

    # An old refusal goes with the next Apply.
    raw.send_update(_uuid(panel.q11), 99999.0)
    wait_for(lambda: "Q11 = 99999 is outside" in panel.notice.content, 10, "Q11 refused")
    raw.click(panel.apply._impl.uuid)
    wait_for(lambda: panel.notice.content == "", 10, "the old refusal cleared")
    wait_for(lambda: robot.sent_params, 10, "the Apply sent")


def test_a_typed_e_puts_the_box_back_where_typing_began(page) -> None:
    panel, raw, robot = page
    start = panel.q11.good
    guard = wait_for(lambda: raw.uuid_of("typing guard"), 10, "the hidden guard field")
    raw.send_update(_uuid(panel.q11), 1.0)  # the "1" of "1e30", sent before the "e"
    wait_for(lambda: panel.q11.good == 1.0, 10, "Q11 = 1 on the server")
    report = {"seq": 1, "label": "Q11", "typed": "e", "start": f"{start:g}"}
    raw.send_update(guard, json.dumps(report))
    wait_for(lambda: "Q11: 'e' refused" in panel.notice.content, 10, "the refusal")
    assert panel.q11.good == start
    assert panel.q11.handle.value == start
    assert f"kept {start:g}" in panel.notice.content
    # The preview follows the value the box went back to.
    wait_for(lambda: "K1" in panel.preview.content, 10, "the preview")
    # A report for a box this panel does not have changes nothing.
    raw.send_update(guard, json.dumps({**report, "seq": 2, "label": "Turbo"}))
    raw.send_update(guard, json.dumps({**report, "seq": 3, "label": "K1", "typed": "n"}))
    wait_for(lambda: "K1: 'n' refused (only digits" in panel.k_notice.content, 10, "")
    assert robot.sent_params == []


@pytest.mark.parametrize(
    "value",
    [
        None,
        3,
        "",
        "not json",
        "[1, 2]",
        json.dumps({"label": 1, "typed": "e", "start": ""}),
        json.dumps({"label": "Q11", "typed": "e"}),
        "x" * 400,
    ],
)
def test_malformed_reports_are_ignored(value: object) -> None:
    assert parse_refusal(value) is None


def test_a_report_s_start_is_a_number_or_nothing() -> None:
    def start(text: str) -> float | None:
        report = json.dumps({"label": "R", "typed": "e", "start": text})
        parsed = parse_refusal(report)
        assert parsed is not None
        return parsed.start

    assert start("3") == 3.0
    assert start("") is None
    assert start("nan") is None
    assert start("1e400") is None
    assert start("abc") is None
    e = TypedRefusal("R", "e", 3.0).reason()
    assert e == "R: 'e' refused (scientific notation cannot be typed here: type the plain decimal)"
