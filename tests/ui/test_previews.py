"""The design previews on one worker thread: the newest request per key, never before a command."""

from __future__ import annotations

import logging
import threading
import time
from typing import Any

import pytest

from groundstation.design.lqr import design_lqr
from groundstation.ui.controller import Controller
from groundstation.ui.design_adapter import StationDesigner
from groundstation.ui.preview_worker import PreviewWorker
from protocol.spec import Command, Mode
from tests.ui.conftest import wait_for
from tests.ui.fakes import FakeRobot


@pytest.fixture
def worker():
    w = PreviewWorker()
    yield w
    w.close()


def _blocked(worker: PreviewWorker, key: object) -> threading.Event:
    """Occupy the worker with a job of ``key`` until the returned event is set."""
    started, release = threading.Event(), threading.Event()

    def job() -> None:
        started.set()
        release.wait(10)

    worker.submit(key, job)
    assert started.wait(10)
    return release


def test_a_drag_computes_only_its_newest_value(worker: PreviewWorker) -> None:
    ran: list[int] = []
    release = _blocked(worker, "busy")
    for value in range(100):
        worker.submit(("client", "design"), lambda v=value: ran.append(v))
    assert worker.pending() == 1
    release.set()
    assert worker.wait_idle(10)
    assert ran == [99]
    assert worker.dropped == 99
    assert worker.ran == 2


def test_keys_run_in_the_order_of_their_newest_request(worker: PreviewWorker) -> None:
    ran: list[str] = []
    release = _blocked(worker, "busy")
    worker.submit("a", lambda: ran.append("a1"))
    worker.submit("b", lambda: ran.append("b"))
    worker.submit("a", lambda: ran.append("a2"))  # a moves behind b: b was asked for earlier
    release.set()
    assert worker.wait_idle(10)
    assert ran == ["b", "a2"]


def test_a_gone_client_s_previews_are_dropped(worker: PreviewWorker) -> None:
    ran: list[str] = []
    release = _blocked(worker, "busy")
    worker.submit((7, "design"), lambda: ran.append("7 design"))
    worker.submit((7, "kalman"), lambda: ran.append("7 kalman"))
    worker.submit((8, "design"), lambda: ran.append("8 design"))
    assert worker.discard(7) == 2
    release.set()
    assert worker.wait_idle(10)
    assert ran == ["8 design"]


def test_a_failing_job_is_one_log_line_and_the_worker_goes_on(
    worker: PreviewWorker, caplog: pytest.LogCaptureFixture
) -> None:
    ran: list[str] = []

    def broken() -> None:
        raise ZeroDivisionError("division by zero")

    with caplog.at_level(logging.INFO, logger="groundstation.ui.preview_worker"):
        worker.submit("x", broken)
        worker.submit("y", lambda: ran.append("y"))
        assert worker.wait_idle(10)
    assert ran == ["y"]
    lines = [r.getMessage() for r in caplog.records if r.levelno >= logging.INFO]
    assert lines == ["preview 'x' failed: ZeroDivisionError: division by zero"]
    assert all(r.exc_info is None for r in caplog.records if r.levelno >= logging.INFO)


def test_after_close_nothing_runs(worker: PreviewWorker) -> None:
    worker.close()
    assert worker.submit("x", lambda: None) is False
    assert worker.ran == 0


def test_designs_are_remembered_so_preview_live_and_apply_cost_one() -> None:
    designer = StationDesigner()
    first = designer.lqr(1650.0, 25.0, 1.0)
    again = designer.lqr(1650.0, 25.0, 1.0)
    assert again is first
    assert designer.designs == 1
    assert first.k1 == pytest.approx(46.5885, abs=1e-3)  # the paper's Table 2, first row
    small = StationDesigner(cache_size=2)
    for q11 in (100.0, 200.0, 300.0, 100.0):
        small.lqr(q11, 25.0, 1.0)
    assert small.designs == 4  # 100 was the oldest of three: forgotten


def test_live_candidates_are_designed_off_the_callers_thread() -> None:
    robot = FakeRobot()
    robot.ack_params = False
    designer = StationDesigner()
    c = Controller(robot, designer, sim=robot)
    robot.listeners.append(c)
    robot.step(1)
    try:
        c.set_live(True)
        release = _blocked(c.previews, "busy")
        t0 = time.perf_counter()
        for q11 in range(1000, 2000, 10):
            c.live_lqr(float(q11), 25.0, 2.0)
        calls_s = time.perf_counter() - t0
        assert designer.designs == 0  # nothing designed on the caller's thread
        release.set()
        assert c.previews.wait_idle(20)
        c.tick()
        assert [p.q_phi for p in robot.sent_params] == [1990.0]
        assert designer.designs == 1
        # 100 slider moves cost the callbacks far less than one design each (~10 ms).
        assert calls_s < 0.5
        # Live switched off while a design waits: its candidate is never sent.
        robot.answer_params()
        release = _blocked(c.previews, "busy")
        c.live_lqr(1500.0, 25.0, 2.0)
        c.set_live(False)
        release.set()
        assert c.previews.wait_idle(20)
        c.set_live(True)
        c._clock = lambda: 1e6  # past the live period
        c.tick()
        assert [p.q_phi for p in robot.sent_params] == [1990.0]
    finally:
        c.close()


@pytest.mark.timeout(120)
def test_a_slider_flood_from_a_page_neither_delays_disarm_nor_designs_stale_values() -> None:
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
        client_id = next(iter(clients))
        panel: Any = wait_for(lambda: app.panel(client_id), 30, "its controls")
        assert controller.previews.wait_idle(30)
        controller.command(Command.ARM)
        assert robot.mode == Mode.ARMED
        q11 = panel.q11.handle._impl.uuid
        values = [float(v) for v in range(1000, 4000, 10)]  # 300 moves of a drag
        before = designer.designs
        for v in values:
            raw.send_update(q11, v)
        raw.click(panel.disarm._impl.uuid)
        t_click = time.monotonic()
        wait_for(lambda: Command.DISARM in robot.sent_commands, 10, "DISARM at the robot")
        disarm_s = time.monotonic() - t_click
        want = design_lqr((values[-1], panel.q22.good), panel.r.good).gains
        shown = f"**K1** = {want['k_phi']:.4f}, **K2** = {want['k_phidot']:.4f}"
        wait_for(lambda: shown in panel.preview.content, 30, "the preview of the last value")
        assert panel.q11.good == values[-1]
        designs = designer.designs - before
        logging.getLogger(__name__).warning(
            "disarm after the flood: %.0f ms; %d designs for 300 moves", disarm_s * 1e3, designs
        )
        assert designs < len(values) / 3
        assert disarm_s < 2.0
    finally:
        raw.close()
        app.stop()
        server.stop()
