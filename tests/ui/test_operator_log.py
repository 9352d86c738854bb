"""Every operator action in the live UI is in the recording's ``/log`` and in ``inspect``.

The station (web server, the firmware ELF in simavr, the session, the recorder)
with one raw websocket client as the "page": it clicks what a user clicks, and
the test reads the finished MCAP file back (``/log``, ``/params``) and the
summary ``groundstation inspect`` prints.
"""

from __future__ import annotations

import json
import time
from pathlib import Path
from typing import Any

import pytest
from mcap.reader import make_reader

from groundstation.record.commands import run_inspect_command
from groundstation.record.reader import open_recording
from groundstation.record.summary import summarize
from groundstation.ui.operators import Operator, acting_as, operator_of
from protocol.messages import params_hash
from protocol.spec import Command, Mode
from tests.ui.conftest import only_client, panel_of, wait_for
from tests.ui.rawclient import RawClient

pytestmark = [pytest.mark.sim, pytest.mark.timeout(240)]


def read_all(path: Path) -> tuple[dict[str, list[tuple[int, dict[str, Any]]]], object]:
    """Every message of a recording by topic, in log-time order: (log time, decoded JSON)."""
    by_topic: dict[str, list[tuple[int, dict[str, Any]]]] = {}
    with path.open("rb") as f:
        reader = make_reader(f)
        for _schema, channel, message in reader.iter_messages(log_time_order=True):
            by_topic.setdefault(channel.topic, []).append(
                (message.log_time, json.loads(message.data))
            )
        return by_topic, reader.get_summary()


def ui_events(station: Any) -> list[tuple[str, str]]:
    """The operator lines the session logged so far: (code, text)."""
    return [(e.code, e.text) for _, e in station.session.snapshot().events if e.source == "ui"]


def logged(station: Any, code: str, count: int = 1) -> str:
    """Wait until the session logged ``count`` operator lines of ``code``; the last one's text."""
    lines = wait_for(
        lambda: (found := [t for c, t in ui_events(station) if c == code]) and len(found) >= count
        and found,
        20,
        f"{count} ui.{code} line(s)",
    )  # fmt: skip
    return str(lines[-1])


def mode(station: Any, want: Mode, timeout_s: float = 30.0) -> None:
    wait_for(lambda: station.session.snapshot().mode == want, timeout_s, want.name)


@pytest.fixture
def recording_station(station_factory: Any, tmp_path: Path) -> Any:
    return station_factory(record_dir=tmp_path / "rec")


def finish(station: Any) -> Path:
    path = station.recording.stop()
    assert path is not None and path.exists()
    return Path(path)


def log_of(path: Path) -> list[dict[str, Any]]:
    by_topic, _ = read_all(path)
    return [m for _, m in by_topic["/log"]]


def test_every_action_from_the_page_is_in_the_recording_and_inspect(
    recording_station: Any, capsys: pytest.CaptureFixture[str]
) -> None:
    station = recording_station
    raw = RawClient(station.address.url)
    try:
        panel = panel_of(station)
        mode(station, Mode.READY, 60)
        raw.click(panel.calibrate._impl.uuid)
        logged(station, "calibrate")
        mode(station, Mode.CALIBRATING, 10)
        mode(station, Mode.READY, 30)
        raw.click(panel.arm._impl.uuid)
        logged(station, "arm")
        mode(station, Mode.ARMED, 10)
        raw.click(panel.nudge_forward._impl.uuid)  # the paper's law holds no x: refused
        assert "NUDGE" in logged(station, "refused")
        time.sleep(1.0)
        raw.click(panel.push._impl.uuid)
        assert "push 1 rad/s" in logged(station, "push")
        time.sleep(1.5)
        raw.click(panel.set_tilt._impl.uuid)
        assert "set tilt 5 deg" in logged(station, "set_tilt")
        raw.click(panel.apply._impl.uuid)
        logged(station, "apply")
        wait_for(lambda: station.controller.param_state().outcome == "applied", 15, "applied")
        raw.click(panel.revert._impl.uuid)
        logged(station, "revert")
        wait_for(lambda: station.controller.param_state().outcome == "applied", 15, "reverted")
        raw.click(panel.disarm._impl.uuid)
        logged(station, "disarm")
        wait_for(lambda: station.session.snapshot().mode != Mode.ARMED, 10, "not ARMED")
        raw.click(panel.sim_reset._impl.uuid)
        logged(station, "reset")
        raw.click(panel.save._impl.uuid)
        logged(station, "save_params")
        time.sleep(0.5)
    finally:
        raw.close()
    path = finish(station)

    entries = log_of(path)
    names = [m["name"] for m in entries]
    for code in (
        "calibrate",
        "arm",
        "push",
        "set_tilt",
        "apply",
        "revert",
        "disarm",
        "reset",
        "save_params",
    ):
        assert f"ui.{code}" in names, code
    refused = [m for m in entries if m["name"] == "ui.refused"]
    assert len(refused) == 1 and refused[0]["message"].startswith("NUDGE")
    assert refused[0]["level"] == 3

    with open_recording(path) as recording:
        summary = summarize(recording)
    assert summary.push_count == 1  # the page's push is a push of the recording
    codes = [a["name"] for a in summary.operator_actions]
    assert codes == [
        "ui.record_start",  # by the station: --record
        "ui.calibrate",
        "ui.arm",
        "ui.refused",
        "ui.push",
        "ui.set_tilt",
        "ui.apply",
        "ui.revert",
        "ui.disarm",
        "ui.reset",
        "ui.save_params",
    ]
    run_inspect_command(path, as_json=False)
    text = capsys.readouterr().out
    assert "operator      11 actions" in text
    assert "recording session-" in text
    assert "pushes        1," in text
    for line in ("ARM", "simulation push 1 rad/s", "LQR design", "revert", "DISARM"):
        assert line in text
    run_inspect_command(path, as_json=True)
    data = json.loads(capsys.readouterr().out)
    assert [a["name"] for a in data["operator_actions"]] == codes


def test_an_action_names_the_client_that_took_it(recording_station: Any) -> None:
    station = recording_station
    raw = RawClient(station.address.url)
    try:
        client = only_client(station)
        mode(station, Mode.READY, 60)
        operator = operator_of(client)
        assert operator == Operator(client.client_id, None)  # loopback: no address
        with acting_as(operator):
            station.controller.command(Command.ARM)
        mode(station, Mode.ARMED, 10)
        with acting_as(Operator(7, "192.168.4.20")):
            station.controller.sim_push(0.5)
        station.controller.sim_push(0.25)  # not from a page: no client to name
        logged(station, "push", 2)
        with acting_as(operator):  # a parameter file, as `groundstation params save` writes
            station.controller.load_params("[params]\nkf_r = 2.0\n", "bench.toml")
            logged(station, "load")
            wait_for(lambda: station.controller.param_state().outcome == "applied", 15, "loaded")
            station.controller.load_params("[params]\nkf_r = -1.0\n", "bad.toml")
    finally:
        raw.close()
    assert station.session.params_state().applied.kf_r == 2.0
    path = finish(station)
    entries = {m["message"]: m["name"] for m in log_of(path)}
    label = f"client {client.client_id}"
    loads = [m for m in entries if m.startswith(f"parameter file bench.toml by {label}: sent")]
    assert len(loads) == 1 and entries[loads[0]] == "ui.load"
    assert "R_measure = 2" in loads[0]
    refused = [m for m in entries if m.startswith(f"parameter file bad.toml by {label}:")]
    assert len(refused) == 1 and entries[refused[0]] == "ui.refused"
    assert "kf_r = -1 is outside" in refused[0]
    assert entries[f"ARM by client {client.client_id}: sent"] == "ui.arm"
    assert entries["simulation push 0.5 rad/s by client 7 from 192.168.4.20: done"] == "ui.push"
    assert entries["simulation push 0.25 rad/s: done"] == "ui.push"


def test_a_recording_started_from_the_record_tab_holds_the_running_set(station: Any) -> None:
    # Started well after the robot acknowledged its set: no ack follows in the file.
    mode(station, Mode.READY, 60)
    applied = wait_for(lambda: station.session.params_state().applied, 10, "an applied set")
    time.sleep(1.0)
    station.recording.start()
    time.sleep(1.0)
    path = finish(station)
    by_topic, _ = read_all(path)
    params = by_topic["/params"]
    assert len(params) == 1
    first_t, first = params[0]
    assert first["request_id"] == 0
    assert first["hash"] == params_hash(applied)
    assert (first["k1"], first["k2"]) == pytest.approx((applied.k_phi, applied.k_phidot))
    telemetry = by_topic["/telemetry"]
    assert telemetry and first_t <= telemetry[0][0]  # before the first frame
    with open_recording(path) as recording:
        summary = summarize(recording)
    assert summary.param_change_count == 1
    assert summary.param_changes[0]["k1"] == pytest.approx(applied.k_phi)


def test_a_record_option_file_starts_with_the_set_the_robot_runs(recording_station: Any) -> None:
    station = recording_station
    mode(station, Mode.READY, 60)
    applied = wait_for(lambda: station.session.params_state().applied, 10, "an applied set")
    time.sleep(0.5)
    path = finish(station)
    by_topic, _ = read_all(path)
    hashes = [m["hash"] for _, m in by_topic["/params"]]
    # The robot file's set is in the file (its ack, or the set in effect at the start).
    assert hashes and hashes[-1] == params_hash(applied)
    assert by_topic["/params"][0][0] <= by_topic["/telemetry"][0][0]


def test_each_controller_action_is_one_line_naming_its_operator() -> None:
    """Against the in-process test robot: an accepted nudge and every other kind of line."""
    from groundstation.design.lqr import POSITION_HOLD_WEIGHTS
    from groundstation.ui.controller import Controller
    from groundstation.ui.design_adapter import StationDesigner
    from tests.ui.fakes import FakeRobot

    robot = FakeRobot()
    c = Controller(robot, StationDesigner(), sim=robot)
    robot.listeners.append(c)
    robot.step(1)
    me = Operator(4, "10.1.2.3")
    with acting_as(me):
        c.apply_lqr4(*POSITION_HOLD_WEIGHTS, 3.0)
        c.command(Command.ARM)
        robot.step(1)
        c.nudge(5.0, 1)
        c.nudge(50.0, 1)  # beyond the rule: refused
        c.set_live(True)
        c.set_live(False)
        c.apply_kalman(0.002, 0.003, 1.0)
        c.revert()
    lines = [(code, text) for _level, source, code, text in robot.events if source == "ui"]
    by = "by client 4 from 10.1.2.3"
    assert [code for code, _ in lines] == [
        "control_mode",
        "apply",
        "arm",
        "nudge",
        "refused",
        "live",
        "live",
        "apply",
        "revert",
    ]
    texts = dict(lines[2:])  # the last line of each code
    assert texts["nudge"] == f"NUDGE +5.0 cm {by}: sent"
    assert texts["arm"] == f"ARM {by}: sent"
    assert lines[1][1].startswith(f"position-hold design {by}: sent K_x = ")
    assert texts["apply"].startswith(f"Kalman tuning {by}: sent ")
    assert texts["apply"].endswith("Q_angle = 0.002, Q_bias = 0.003, R_measure = 1")
    assert texts["refused"].startswith(f"NUDGE {by}: station refused: ")
    assert texts["revert"].startswith(f"revert {by}: sent K_x = ")
    assert texts["revert"].endswith("Q_angle = 0.001, Q_bias = 0.003, R_measure = 1")


def test_a_click_in_the_page_names_its_client(recording_station: Any) -> None:
    station = recording_station
    raw = RawClient(station.address.url)
    try:
        panel = panel_of(station)
        client = only_client(station)
        mode(station, Mode.READY, 60)
        raw.click(panel.arm._impl.uuid)
        text = logged(station, "arm")
    finally:
        raw.close()
    assert text == f"ARM by client {client.client_id}: sent"
