"""The message layer on a real viser server: type checks, budget, lanes, safety first.

Each test starts the station's server (``start_server``, which installs the
dispatcher) with a few per-client widgets whose callbacks record what ran,
and drives it with raw websocket clients, as a modified page would.
"""

from __future__ import annotations

import logging
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from typing import Any

import pytest
import viser

from groundstation.ui.dispatch import mark_safety, value_refusal
from groundstation.ui.server import served, start_server
from tests.ui.conftest import wait_for
from tests.ui.rawclient import RawClient


@dataclass
class Widgets:
    """One client's widgets and what their callbacks saw."""

    client_id: int
    handles: dict[str, Any]
    seen: list[tuple[str, object, float]] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def record(self, name: str, value: object) -> None:
        with self.lock:
            self.seen.append((name, value, time.monotonic()))

    def of(self, name: str) -> list[tuple[str, object, float]]:
        with self.lock:
            return [s for s in self.seen if s[0] == name]


class Ui:
    def __init__(self, *, slow_slider_s: float = 0.0, slow_click_s: float = 0.0) -> None:
        self.server, self.address = start_server("127.0.0.1", 0)
        self.dispatcher = served(self.server).dispatcher
        self.clients: dict[int, Widgets] = {}
        self._slow_slider_s = slow_slider_s
        self._slow_click_s = slow_click_s
        self.server.on_client_connect(self._build)

    def _build(self, client: viser.ClientHandle) -> None:
        gui = client.gui
        handles = {
            "slider": gui.add_slider("Q11", 0.0, 100.0, 0.5, 1.0),
            "number": gui.add_number("K1", 2.0),
            "check": gui.add_checkbox("Live", False),
            "text": gui.add_text("note", ""),
            "go": gui.add_button("Go"),
            "stop": mark_safety(gui.add_button("Disarm")),
        }
        w = Widgets(client.client_id, handles)

        def on_value(name: str, slow_s: float) -> Any:
            def cb(_event: Any) -> None:
                if slow_s:
                    time.sleep(slow_s)
                w.record(name, handles[name].value)

            return cb

        handles["slider"].on_update(on_value("slider", self._slow_slider_s))
        handles["number"].on_update(on_value("number", 0.0))
        handles["check"].on_update(on_value("check", 0.0))
        handles["text"].on_update(on_value("text", 0.0))
        handles["go"].on_click(on_value("go", self._slow_click_s))
        handles["stop"].on_click(on_value("stop", 0.0))
        self.clients[client.client_id] = w

    def connect(self) -> tuple[RawClient, Widgets]:
        before = set(self.clients)
        raw = RawClient(self.address.url)
        new = wait_for(lambda: set(self.clients) - before, 20, "the client's widgets")
        w = self.clients[next(iter(new))]
        time.sleep(0.2)  # the widgets' callbacks are attached right after they are built
        return raw, w

    def close(self) -> None:
        self.server.stop()


@pytest.fixture
def ui() -> Iterator[Ui]:
    u = Ui()
    yield u
    u.close()


def uuid(w: Widgets, name: str) -> str:
    return str(w.handles[name]._impl.uuid)


@pytest.mark.parametrize(
    ("current", "value", "ok"),
    [
        (1.0, 7.25, True),
        (1.0, 7, True),
        (1.0, "7.25", False),
        (1.0, True, False),
        (1.0, None, False),
        (1, 2.5, True),
        (False, True, True),
        (False, 1, False),
        ("", "x", True),
        ("", 3, False),
        ("", "x" * 5000, False),
        ((1.0, 2.0), [3.0, 4.0], True),
        ((1.0, 2.0), [3.0], False),
        ((1.0, 2.0), [3.0, "4"], False),
        (None, b"file", False),
    ],
)
def test_value_types(current: object, value: object, ok: bool) -> None:
    assert (value_refusal(current, value) is None) is ok


def test_strings_and_bools_never_reach_a_number(
    ui: Ui, caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture[str]
) -> None:
    raw, w = ui.connect()
    try:
        with caplog.at_level(logging.WARNING, logger="groundstation.ui.dispatch"):
            for _ in range(50):
                raw.send_update(uuid(w, "slider"), "7.25")
                raw.send_update(uuid(w, "slider"), True)
                raw.send_update(uuid(w, "number"), "3")
                raw.send_update(uuid(w, "check"), 1)
            raw.send(
                {"type": "GuiUpdateMessage", "uuid": uuid(w, "go"), "updates": {"disabled": 0}}
            )
            raw.send_update(uuid(w, "number"), 4.5)  # the positive control
            wait_for(lambda: w.of("number"), 10, "the valid number")
            time.sleep(0.3)
        assert w.handles["slider"].value == 1.0
        assert w.handles["number"].value == 4.5
        assert w.handles["check"].value is False
        assert w.of("slider") == [] and w.of("check") == []
        assert [v for _, v, _ in w.of("number")] == [4.5]
        lines = [r.getMessage() for r in caplog.records if r.name == "groundstation.ui.dispatch"]
        # 201 refusals within a second: one line (the rest are counted, not printed).
        assert len(lines) == 1, lines
        assert "'Q11' needs a number, got str '7.25'" in lines[0]
        stats = ui.dispatcher.stats(w.client_id)
        assert stats is not None and stats.refused == 201
    finally:
        raw.close()
    wait_for(lambda: (s := ui.dispatcher.stats(w.client_id)) and s.closed, 10, "the client gone")
    err = capfd.readouterr().err
    assert "Traceback" not in err


def test_a_flood_of_values_coalesces_and_the_newest_wins() -> None:
    u = Ui(slow_slider_s=0.02)
    try:
        raw, w = u.connect()
        sent = [round(0.5 * i, 1) for i in range(1, 201)]
        for v in sent:
            raw.send_update(uuid(w, "slider"), v)
        wait_for(lambda: w.handles["slider"].value == sent[-1], 20, "the newest value")
        wait_for(lambda: w.of("slider") and w.of("slider")[-1][1] == sent[-1], 20, "its callback")
        time.sleep(0.5)
        runs = w.of("slider")
        stats = u.dispatcher.stats(w.client_id)
        assert stats is not None
        # 200 values, a 20 ms callback: far fewer runs than values, the last one the newest.
        assert len(runs) < 60, len(runs)
        assert runs[-1][1] == sent[-1]
        assert stats.coalesced + stats.parked > 100
        raw.close()
    finally:
        u.close()


def test_disarm_runs_at_once_whatever_another_client_queues() -> None:
    u = Ui(slow_slider_s=0.2, slow_click_s=0.2)
    try:
        hostile, a = u.connect()
        operator, b = u.connect()
        stop_flood = threading.Event()

        def flood() -> None:
            i = 0
            while not stop_flood.is_set():
                hostile.send_update(uuid(a, "slider"), float(i % 200) / 2)
                hostile.click(uuid(a, "go"))
                i += 1
                time.sleep(0.002)  # ~500 values and 500 clicks a second

        t = threading.Thread(target=flood, daemon=True)
        t.start()
        try:
            time.sleep(1.0)
            latencies = []
            for _ in range(5):
                n = len(b.of("stop"))
                t0 = time.monotonic()
                operator.click(uuid(b, "stop"))
                wait_for(lambda n=n: len(b.of("stop")) > n, 5, "the Disarm callback")
                latencies.append(b.of("stop")[-1][2] - t0)
                time.sleep(0.2)
            # An ordinary click of the operator waits at most for its own lane's turn.
            t0 = time.monotonic()
            operator.click(uuid(b, "go"))
            wait_for(lambda: b.of("go"), 5, "the operator's own click")
            own_click_s = b.of("go")[-1][2] - t0
        finally:
            stop_flood.set()
            t.join(2)
        assert max(latencies) < 0.1, latencies
        assert own_click_s < 1.0, own_click_s
        runs = [r for r in u.dispatcher.safety_runs if r.client_id == b.client_id]
        assert len(runs) == 5
        assert max(r.started_s - r.received_s for r in runs) < 0.05
        hostile.close()
        operator.close()
    finally:
        u.close()


def test_a_client_that_leaves_loses_its_waiting_work() -> None:
    u = Ui(slow_click_s=0.1)
    try:
        raw, w = u.connect()
        for _ in range(300):
            raw.click(uuid(w, "go"))
        wait_for(lambda: w.of("go"), 10, "the first click running")
        raw.close()
        stats = wait_for(
            lambda: (s := u.dispatcher.stats(w.client_id)) and s.closed and s, 10, "the disconnect"
        )
        ran_at_close = len(w.of("go"))
        time.sleep(1.5)
        after = len(w.of("go")) - ran_at_close
        # At most the click that was running when it left finishes; nothing starts after.
        assert after <= 1, after
        assert stats.executed_after_close == 0
        assert stats.dropped_disconnect + stats.dropped_full + stats.dropped_rate > 200
    finally:
        u.close()


def test_uploads_forms_and_unknown_widgets_are_refused(ui: Ui) -> None:
    import os

    raw, w = ui.connect()
    try:
        gui = ui.server.get_clients()[w.client_id].gui
        rss_before = _rss_bytes(os.getpid())
        part = b"\0" * (900 * 1024)
        for i in range(40):  # 36 MB at an input that is no upload button
            raw.send(
                {
                    "type": "FileTransferStartUpload",
                    "source_component_uuid": uuid(w, "text"),
                    "transfer_uuid": f"t{i}",
                    "filename": "x.bin",
                    "mime_type": "application/octet-stream",
                    "part_count": 2,
                    "size_bytes": 2 * len(part),
                }
            )
            raw.send(
                {
                    "type": "FileTransferPart",
                    "source_component_uuid": uuid(w, "text"),
                    "transfer_uuid": f"t{i}",
                    "part_index": 0,
                    "content": part,
                }
            )
        raw.send({"type": "GuiFormSubmitMessage", "uuid": uuid(w, "go")})
        raw.send_update("not-a-widget", 1.0)
        raw.send_update(uuid(w, "number"), 5.0)
        wait_for(lambda: w.of("number"), 10, "the valid update after them")
        assert gui._current_file_upload_states == {}
        assert ui.server.gui._current_file_upload_states == {}
        assert _rss_bytes(os.getpid()) - rss_before < 16e6
        stats = ui.dispatcher.stats(w.client_id)
        assert stats is not None and stats.refused == 82
    finally:
        raw.close()


def test_a_message_viser_cannot_decode_is_one_line(
    ui: Ui, caplog: pytest.LogCaptureFixture, capfd: pytest.CaptureFixture[str]
) -> None:
    raw, _w = ui.connect()
    with caplog.at_level(logging.WARNING, logger="groundstation.ui.server"):
        raw._ws.send(b"\xc1 not msgpack")
        wait_for(
            lambda: any("cannot read" in r.getMessage() for r in caplog.records), 10, "the line"
        )
    raw.close()
    lines = [r for r in caplog.records if r.name == "groundstation.ui.server"]
    assert len(lines) == 1
    assert "Traceback" not in capfd.readouterr().err
    # The station goes on serving others.
    other, w2 = ui.connect()
    other.send_update(uuid(w2, "number"), 3.0)
    wait_for(lambda: w2.of("number"), 10, "another client's update")
    other.close()


def _rss_bytes(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")
