"""The web UI's exposure: loopback by default, remote only on request, read-only means read-only.

The read-only test talks to viser's websocket directly (``wsclient.py``), as a
modified page could: it sends GUI updates, button holds, form submits and
command triggers for every GUI element it was shown, with values of every
type, and then checks at the robot (a pty robot that logs every frame the
station sends) that nothing but the station's own PING/PARAM_GET arrived, and
that no recording started. The same raw clicks on a control station do arm the
robot, which shows that the messages are the real thing.
"""

from __future__ import annotations

import http.client
import logging
import os
import signal
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from groundstation.link.pty_robot import PtyRobot
from groundstation.ui.run import LiveStation, StationOptions
from groundstation.ui.server import served
from protocol.messages import CommandMsg, ParamGet, ParamSet
from protocol.spec import Command, Mode

from .flood import DisarmWatch, Flood
from .helpers import ROOT, wait_until
from .wsclient import WsClient

STATION = ROOT / ".venv" / "bin" / "groundstation"


@pytest.fixture
def robot(tmp_path: Path) -> Iterator[PtyRobot]:
    peer = PtyRobot(tmp_path / "ttyROBOT", telemetry_hz=200.0)
    peer.start()
    try:
        yield peer
    finally:
        peer.stop()


def listening_addresses(port: int) -> set[str]:
    """Local addresses in LISTEN state on ``port`` (from /proc/net/tcp and tcp6)."""
    found: set[str] = set()
    for table in ("/proc/net/tcp", "/proc/net/tcp6"):
        with open(table) as f:
            next(f)
            for line in f:
                fields = line.split()
                local, state = fields[1], fields[3]
                addr_hex, port_hex = local.rsplit(":", 1)
                if state != "0A" or int(port_hex, 16) != port:
                    continue
                if len(addr_hex) == 8:
                    found.add(".".join(str(b) for b in reversed(bytes.fromhex(addr_hex))))
                else:
                    found.add(addr_hex)
    return found


def run_station(*args: str, cwd: Path) -> subprocess.Popen[str]:
    return subprocess.Popen(
        [str(STATION), "ui", *args],
        cwd=cwd,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )


def read_until(proc: subprocess.Popen[str], text: str, timeout_s: float = 60.0) -> list[str]:
    assert proc.stderr is not None
    lines: list[str] = []
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        line = proc.stderr.readline()
        if not line:
            break
        lines.append(line.rstrip("\n"))
        if text in line:
            return lines
    raise AssertionError(f"{text!r} not printed: {lines}")


def finish(proc: subprocess.Popen[str]) -> str:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
    try:
        _, err = proc.communicate(timeout=20)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
    return err


def test_ui_listens_on_loopback_only_by_default(robot: PtyRobot, tmp_path: Path) -> None:
    proc = run_station("--serial", str(robot.port_path), "--http-port", "0", cwd=tmp_path)
    try:
        lines = read_until(proc, " live on ")
        url = lines[-1].split(" live on ")[1].split()[0].rstrip(",")
        assert url.startswith("http://127.0.0.1:")
        port = int(url.rsplit(":", 1)[1])
        assert listening_addresses(port) == {"127.0.0.1"}
        assert not any("warning" in x for x in lines)
    finally:
        finish(proc)


def test_non_loopback_host_needs_the_opt_in_and_warns(robot: PtyRobot, tmp_path: Path) -> None:
    refused = run_station(
        "--serial", str(robot.port_path), "--host", "0.0.0.0", "--http-port", "0", cwd=tmp_path
    )
    _, err = refused.communicate(timeout=60)
    assert refused.returncode == 2  # a usage error, found before anything starts
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1, err
    assert "--allow-remote" in lines[0]
    proc = run_station(
        "--serial",
        str(robot.port_path),
        "--host",
        "0.0.0.0",
        "--allow-remote",
        "--http-port",
        "0",
        cwd=tmp_path,
    )
    try:
        lines = read_until(proc, "warning")
        assert any("authentication" in x for x in lines)
    finally:
        finish(proc)


@pytest.fixture
def make_station(tmp_path: Path) -> Iterator[Any]:
    started: list[LiveStation] = []

    def make(robot: PtyRobot, *, read_only: bool) -> LiveStation:
        st = LiveStation(
            StationOptions(
                serial=str(robot.port_path),
                http_port=0,
                read_only=read_only,
                recordings_dir=tmp_path / "recordings",
            )
        )
        started.append(st)
        return st

    yield make
    for st in started:
        st.close()


def _hostile_burst(client: WsClient, elements: dict[str, dict[str, Any]]) -> int:
    """Everything a modified page could send about the elements it knows; the count sent."""
    values: list[Any] = [True, False, 1, 0, 99.0, -5.0, 1e9, "arm", [1.0, 2.0], None]
    sent = 0
    for uuid in elements:
        for value in values:
            client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": value}})
            sent += 1
        client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"disabled": False}})
        client.send({"type": "GuiButtonHoldMessage", "uuid": uuid, "frequency": 10.0})
        client.send({"type": "GuiFormSubmitMessage", "uuid": uuid})
        client.send({"type": "CommandTriggerMessage", "uuid": uuid})
        sent += 4
    return sent


def station_actions(robot: PtyRobot) -> list[object]:
    """What the station sent beyond its own PING (handshake) and PARAM_GET (read-back)."""
    with robot._lock:
        received = list(robot.received)
    return [
        m
        for m in received
        if not isinstance(m, ParamGet)
        and not (isinstance(m, CommandMsg) and m.command == Command.PING)
    ]


def test_read_only_client_cannot_change_anything_even_with_raw_messages(
    robot: PtyRobot, make_station: Any, tmp_path: Path
) -> None:
    station = make_station(robot, read_only=True)
    assert station.address is not None
    client = WsClient(station.address.url)
    try:
        elements = client.wait_elements(3)
        labels = {p.get("label") for p in elements.values()}
        assert not labels & {"Apply", "Arm", "Disarm", "Start recording", "Save to EEPROM"}
        clients = wait_until(station.server.get_clients, 30.0, "the raw client")
        assert station.app.panel(next(iter(clients))) is None  # no control panel built
        time.sleep(1.0)  # the station has set up this client (a control panel would be wired)
        params_before = station.session.params_state()
        sent = _hostile_burst(client, elements)
        assert sent > 20
        time.sleep(2.0)
        assert station_actions(robot) == []
        assert robot.mode == Mode.READY
        after = station.session.params_state()
        assert (after.desired, after.applied, after.robot_hash) == (
            params_before.desired,
            params_before.applied,
            params_before.robot_hash,
        )
        assert not (tmp_path / "recordings").exists() or not any(
            (tmp_path / "recordings").iterdir()
        )
        assert station.recording.state().path is None  # no recording running
    finally:
        client.close()


def test_the_same_raw_click_arms_a_control_station(robot: PtyRobot, make_station: Any) -> None:
    # The positive control of the test above: these raw messages do reach a control panel.
    station = make_station(robot, read_only=False)
    assert station.address is not None
    client = WsClient(station.address.url)
    try:
        # The panel is registered once built and wired: a click before that finds no callback.
        clients = wait_until(station.server.get_clients, 30.0, "the raw client")
        wait_until(lambda: station.app.panel(next(iter(clients))), 30.0, "its controls")
        uuid = wait_until(lambda: client.uuid_of("Arm"), 30.0, "the Arm button")
        wait_until(lambda: station.session.snapshot().mode == Mode.READY, 10.0, "READY")
        client.send({"type": "GuiUpdateMessage", "uuid": uuid, "updates": {"value": True}})
        wait_until(
            lambda: [m for m in station_actions(robot) if isinstance(m, CommandMsg)],
            10.0,
            "the ARM command at the robot",
        )
        commands = [m.command for m in station_actions(robot) if isinstance(m, CommandMsg)]
        assert commands == [Command.ARM]
        assert not [m for m in station_actions(robot) if isinstance(m, ParamSet)]
    finally:
        client.close()


class _TunnelAttempt(Exception):
    pass


@pytest.mark.parametrize("read_only", [True, False])
def test_no_client_can_open_a_share_tunnel(
    robot: PtyRobot, make_station: Any, monkeypatch: pytest.MonkeyPatch, read_only: bool
) -> None:
    import viser._viser

    attempts: list[tuple[str, int]] = []

    class NoTunnel:
        """Stands in for the external share service: records the attempt, never connects."""

        def __init__(self, host: str, port: int) -> None:
            attempts.append((host, port))
            raise _TunnelAttempt(host)

    monkeypatch.setattr(viser._viser, "ViserTunnel", NoTunnel)
    station = make_station(robot, read_only=read_only)
    assert station.address is not None
    client = WsClient(station.address.url)
    try:
        client.wait_elements(3)
        client.send({"type": "ShareUrlRequest"})
        time.sleep(1.5)
        assert attempts == [], f"a client made the station open a tunnel to {attempts}"
    finally:
        client.close()


# -- origin, host and token -----------------------------------------------------------


def http_get(
    address: tuple[str, int], host: str, *, path: str = "/", headers: dict[str, str] | None = None
) -> tuple[int, dict[str, str], bytes]:
    """One raw GET with exactly the Host given (http.client would add its own)."""
    conn = http.client.HTTPConnection(*address, timeout=10)
    try:
        conn.putrequest("GET", path, skip_host=True, skip_accept_encoding=True)
        conn.putheader("Host", host)
        for key, value in (headers or {}).items():
            conn.putheader(key, value)
        conn.endheaders()
        r = conn.getresponse()
        return r.status, {k.lower(): v for k, v in r.getheaders()}, r.read()
    finally:
        conn.close()


def refused_status(url: str, **kwargs: Any) -> int:
    """The HTTP status a websocket opening gets; fails if it is accepted."""
    from websockets.exceptions import InvalidStatus

    try:
        client = WsClient(url, **kwargs)
    except InvalidStatus as exc:
        return int(exc.response.status_code)
    client.close()
    raise AssertionError(f"the websocket to {url} with {kwargs} was accepted")


def test_foreign_origin_and_host_get_nothing_and_the_own_page_works(
    robot: PtyRobot, make_station: Any, caplog: pytest.LogCaptureFixture
) -> None:
    station = make_station(robot, read_only=False)
    assert station.address is not None
    port = station.address.port
    own = f"127.0.0.1:{port}"
    with caplog.at_level(logging.WARNING, logger="groundstation.ui.guard"):
        # A cross-site websocket (any page the operator visits) and a page on another port.
        assert refused_status(station.address.url, origin="http://evil.example") == 403
        assert refused_status(station.address.url, origin="http://127.0.0.1:9") == 403
        # DNS rebinding: the attacker's name in Host, for the page and for the websocket.
        status, headers, body = http_get(("127.0.0.1", port), f"evil.example:{port}")
        assert status == 403 and b"<html" not in body.lower()
        assert refused_status(
            station.address.url,
            origin=f"http://evil.example:{port}",
            headers={"Host": f"evil.example:{port}"},
        ) in (400, 403)
    lines = [r.getMessage() for r in caplog.records if r.name == "groundstation.ui.guard"]
    assert len(lines) == 4, lines  # one line each
    assert "Origin 'http://evil.example' is not this station's page" in lines[0]
    # Nothing reached the robot, no client was registered.
    assert station.server.get_clients() == {}
    assert station_actions(robot) == []
    # The station's own page: served, never framed; its own origin gets the controls.
    status, headers, body = http_get(("127.0.0.1", port), own)
    assert status == 200 and b"<html" in body.lower()
    assert headers["x-frame-options"] == "DENY"
    assert headers["content-security-policy"] == "frame-ancestors 'none'"
    client = WsClient(station.address.url, origin=f"http://{own}")
    try:
        wait_until(lambda: client.uuid_of("Disarm"), 30.0, "the controls on the own origin")
    finally:
        client.close()


def test_a_remote_station_gives_nothing_without_its_token(robot: PtyRobot, tmp_path: Path) -> None:
    token = "pr00f-t0ken-of-the-remote-station"
    with LiveStation(
        StationOptions(
            serial=str(robot.port_path),
            host="127.0.0.2",  # another address than the operator's loopback
            http_port=0,
            allow_remote=True,
            token=token,
            recordings_dir=tmp_path / "recordings",
        )
    ) as station:
        assert station.address is not None
        port = station.address.port
        base = station.address.base_url
        assert station.address.url == f"{base}/?token={token}"
        host = f"127.0.0.2:{port}"
        for path in ("/", "/?token=wrong", "/index.html"):
            status, _, body = http_get(("127.0.0.2", port), host, path=path)
            assert status == 401 and b"<html" not in body.lower(), path
        assert refused_status(base) == 401
        assert refused_status(base, headers={"Cookie": "groundstation_token=wrong"}) == 401
        assert station.server.get_clients() == {}
        # The printed URL: the page, and the cookie its websocket (opened without the
        # query) will carry.
        status, headers, body = http_get(("127.0.0.2", port), host, path=f"/?token={token}")
        assert status == 200 and b"<html" in body.lower()
        assert headers["set-cookie"] == (
            f"groundstation_token={token}; Path=/; HttpOnly; SameSite=Strict"
        )
        by_cookie = WsClient(
            base, origin=f"http://{host}", headers={"Cookie": f"groundstation_token={token}"}
        )
        by_query = WsClient(station.address.url)
        try:
            wait_until(lambda: by_cookie.uuid_of("Disarm"), 30.0, "the controls (cookie)")
            wait_until(lambda: by_query.uuid_of("Disarm"), 30.0, "the controls (query)")
        finally:
            by_cookie.close()
            by_query.close()


def test_cli_allow_remote_prints_a_token_url_and_reads_a_fixed_one(
    robot: PtyRobot, tmp_path: Path
) -> None:
    proc = run_station(
        "--serial", str(robot.port_path), "--host", "127.0.0.2", "--allow-remote",
        "--http-port", "0", cwd=tmp_path,
    )  # fmt: skip
    try:
        lines = read_until(proc, " live on ")
        url = lines[-1].split(" live on ")[1].split()[0].rstrip(",")
        assert url.startswith("http://127.0.0.2:") and "/?token=" in url
        token = url.split("/?token=")[1]
        assert len(token) >= 32
        port = int(url.split("/?")[0].rsplit(":", 1)[1])
        assert http_get(("127.0.0.2", port), f"127.0.0.2:{port}")[0] == 401
        assert http_get(("127.0.0.2", port), f"127.0.0.2:{port}", path=f"/?token={token}")[0] == 200
        read_until(proc, "authentication is the token")
    finally:
        finish(proc)
    fixed = "a-fixed-token-from-a-file-123"
    (tmp_path / "token").write_text(fixed + "\n")
    proc = run_station(
        "--serial", str(robot.port_path), "--host", "127.0.0.2", "--allow-remote",
        "--token-file", str(tmp_path / "token"), "--http-port", "0", cwd=tmp_path,
    )  # fmt: skip
    try:
        lines = read_until(proc, " live on ")
        assert lines[-1].rstrip().endswith(f"/?token={fixed}")
    finally:
        finish(proc)
    (tmp_path / "token").write_text("short\n")
    bad = run_station(
        "--serial", str(robot.port_path), "--allow-remote",
        "--token-file", str(tmp_path / "token"), "--http-port", "0", cwd=tmp_path,
    )  # fmt: skip
    _, err = bad.communicate(timeout=60)
    assert bad.returncode == 1
    assert err.strip().splitlines() == [
        f"groundstation: the token file {tmp_path / 'token'} holds a token of 5 characters; "
        "use 16 or more"
    ]


# -- read-only viewers ----------------------------------------------------------------


def test_read_only_clients_cannot_slow_the_plots_or_grow_memory(
    robot: PtyRobot, make_station: Any
) -> None:
    station = make_station(robot, read_only=True)
    assert station.address is not None
    viewers = [WsClient(station.address.url) for _ in range(2)]
    try:
        elements = viewers[0].wait_elements(3)
        assert "client health" not in {p.get("label") for p in elements.values()}
        time.sleep(1.0)
        rss_before = _rss_bytes(os.getpid())
        part = b"\0" * (900 * 1024)
        report = '{"seq": 1, "late_ms": 60000, "fps": 0.1, "hidden": false}'
        for i, uuid in enumerate(list(elements) * 4):
            viewers[0].send_update(uuid, report)  # a fake "my page lags a minute"
            viewers[0].send(
                {
                    "type": "FileTransferStartUpload",
                    "source_component_uuid": uuid,
                    "transfer_uuid": f"t{i}",
                    "filename": "x.bin",
                    "mime_type": "application/octet-stream",
                    "part_count": 2,
                    "size_bytes": 2 * len(part),
                }
            )
            viewers[0].send(
                {
                    "type": "FileTransferPart",
                    "source_component_uuid": uuid,
                    "transfer_uuid": f"t{i}",
                    "part_index": 0,
                    "content": part,
                }
            )
        sent_mb = 4 * len(elements) * len(part) / 1e6
        time.sleep(3.0)
        assert sent_mb > 30
        assert station.app.health.reports() == {}
        assert station.app.governor.rate_hz == pytest.approx(25.0)  # the plots' full rate
        assert _rss_bytes(os.getpid()) - rss_before < 16e6
        gui = station.server.gui
        assert gui._current_file_upload_states == {}
        for client in station.server.get_clients().values():
            assert client.gui._current_file_upload_states == {}
    finally:
        for v in viewers:
            v.close()


def _rss_bytes(pid: int) -> int:
    with open(f"/proc/{pid}/status") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1]) * 1024
    raise AssertionError("no VmRSS")


# -- Disarm first, and a hostile client's work ends with it ---------------------------


@pytest.fixture
def sim_station(tmp_path: Path) -> Iterator[LiveStation]:
    st = LiveStation(StationOptions(http_port=0, recordings_dir=tmp_path / "recordings"))
    try:
        yield st
    finally:
        st.close()


def connect_with_panel(station: LiveStation) -> tuple[WsClient, Any]:
    assert station.address is not None and station.server is not None and station.app is not None
    before = set(station.server.get_clients())
    client = WsClient(station.address.url)
    new = wait_until(lambda: set(station.server.get_clients()) - before, 30.0, "the client")
    client_id = next(iter(new))
    panel = wait_until(lambda: station.app.panel(client_id), 30.0, "its controls")
    time.sleep(0.5)  # wired right after it is registered
    return client, panel


@pytest.mark.sim
@pytest.mark.timeout(300)
def test_disarm_wins_over_a_client_flooding_slider_values(sim_station: LiveStation) -> None:
    """Three ARM/Disarm cycles while another client sends valid Q11 values at 500/s.

    The robot's answer (telemetry not ARMED) must come within 0.1 s of the click
    reaching the station and the operator's "DISARM: OK" within 0.5 s of the
    click, whatever the flood; when the Disarm callback wrote the command is
    logged. Medians of the three cycles: the machine's other jobs starve this
    process for up to a second at random (measured at a load of 20 on two
    cores), which says nothing about the station.
    """
    station = sim_station
    assert station.session is not None and station.server is not None
    assert station.address is not None and station.controller is not None
    operator, operator_panel = connect_with_panel(station)
    before = set(station.server.get_clients())
    flood = Flood(station.address.url, seconds=25.0)
    dispatcher = served(station.server).dispatcher
    session = station.session
    cycles: list[tuple[float, float, float]] = []
    try:
        hostile_id = next(iter(set(station.server.get_clients()) - before))
        wait_until(lambda: session.snapshot().mode == Mode.READY, 60.0, "READY")
        disarm = operator_panel.disarm._impl.uuid
        flood.start()
        for _ in range(3):
            wait_until(lambda: session.snapshot().mode == Mode.READY, 20.0, "READY")
            station.controller.command(Command.ARM)
            wait_until(lambda: session.snapshot().mode == Mode.ARMED, 10.0, "ARMED")
            watch = DisarmWatch()
            session.add_listener(watch)
            wait_until(lambda w=watch: w.armed_seen, 5.0, "ARMED telemetry")
            time.sleep(1.0)  # the flood runs on
            ok_before = operator.texts().count("DISARM: OK")
            runs_before = len(dispatcher.safety_runs)
            t_click = time.monotonic()
            operator.click(disarm)
            wait_until(
                lambda n=ok_before: operator.texts().count("DISARM: OK") > n, 10.0, "DISARM: OK"
            )
            shown_s = time.monotonic() - t_click
            wait_until(lambda w=watch: w.disarmed_s is not None, 10.0, "disarmed telemetry")
            session.remove_listener(watch)
            (run,) = list(dispatcher.safety_runs)[runs_before:]
            assert watch.disarmed_s is not None
            cycles.append((run.done_s - run.received_s, watch.disarmed_s - run.received_s, shown_s))
            # Stood up again and re-calibrated, it is READY for the next cycle.
            station.controller.sim_reset()
            station.controller.command(Command.CALIBRATE)
        rate_hz = flood.result()
    finally:
        flood.close()
        operator.close()
    hostile = dispatcher.stats(hostile_id)
    station_s = sorted(c[0] for c in cycles)
    robot_s = sorted(c[1] for c in cycles)
    shown = sorted(c[2] for c in cycles)
    logging.getLogger(__name__).warning(
        "flood at %.0f/s: Disarm callback done (command written) %s ms after the station got "
        "the click; telemetry disarmed %s ms after; DISARM: OK at the operator %s ms after "
        "the click; the flooder: %s",
        rate_hz,
        [round(x * 1e3, 1) for x in station_s],
        [round(x * 1e3) for x in robot_s],
        [round(x * 1e3) for x in shown],
        hostile,
    )
    assert rate_hz > 450
    assert hostile is not None and hostile.parked > 1000  # the flood did reach the station
    assert robot_s[1] < 0.1, robot_s
    assert shown[1] < 0.5, shown


@pytest.mark.sim
@pytest.mark.timeout(240)
def test_a_hostile_clients_queued_work_stops_when_it_leaves(
    sim_station: LiveStation, tmp_path: Path
) -> None:
    station = sim_station
    assert station.server is not None
    recordings = tmp_path / "recordings"
    hostile, panel = connect_with_panel(station)
    client_id = max(station.server.get_clients())
    start, stop = panel.rec_start._impl.uuid, panel.rec_stop._impl.uuid
    for _ in range(300):
        hostile.click(start)
        hostile.click(stop)
    wait_until(lambda: recordings.exists() and any(recordings.iterdir()), 30.0, "a recording")
    hostile.close()
    stats = wait_until(
        lambda: (s := served(station.server).dispatcher.stats(client_id)) and s.closed and s,
        10.0,
        "the disconnect",
    )
    time.sleep(0.5)  # the one callback that may have been running
    files = sorted(recordings.iterdir())
    time.sleep(3.0)
    assert sorted(recordings.iterdir()) == files  # nothing started after it left
    assert stats.executed_after_close == 0
    assert len(files) < 50, len(files)  # out of 300 starts sent
    assert stats.dropped_rate + stats.dropped_full + stats.dropped_disconnect > 400
