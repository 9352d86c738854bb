"""The recorder's file, read back with the mcap library and checked field by field."""

from __future__ import annotations

import json
import math
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

import msgspec
import pytest
from mcap.reader import make_reader

from groundstation.errors import RecordError
from groundstation.link.stats import LinkStats
from groundstation.listener import SimTruth, StationEvent
from groundstation.record import Recorder, open_recording
from groundstation.record._schemas import TOPICS
from groundstation.record.summary import summarize
from groundstation.record.synthetic import SessionItem, SyntheticSession
from protocol.codec import Received
from protocol.messages import CommandAck, Event, Hello, ParamAck, Params, Telemetry
from protocol.spec import MODE_NAMES, PROTOCOL_VERSION, Fault, Mode, ParamStatus

from .helpers import record_synthetic

WHEEL_M_PER_COUNT = 2 * math.pi * Params.defaults().wheel_radius_m / Params.defaults().enc_cpr


def read_all(path: Path) -> tuple[dict[str, list[tuple[int, dict[str, Any]]]], Any]:
    by_topic: dict[str, list[tuple[int, dict[str, Any]]]] = defaultdict(list)
    with path.open("rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        for _schema, channel, message in reader.iter_messages(log_time_order=False):
            by_topic[channel.topic].append((message.log_time, json.loads(message.data)))
    return by_topic, summary


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, list[SessionItem]]:
    path = tmp_path_factory.mktemp("rec") / "session.mcap"
    items = record_synthetic(path, SyntheticSession(duration_s=8.0, push_s=(5.0,)))
    return path, items


def received(items: list[SessionItem], kind: type) -> list[tuple[int, Received]]:
    out = []
    for item in items:
        if item.kind == "received":
            assert isinstance(item.payload, Received)
            if isinstance(item.payload.message, kind):
                out.append((item.t_ns, item.payload))
    return out


def test_part_file_while_recording_then_renamed(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    recorder = Recorder(path)
    assert recorder.part_path == tmp_path / "a.mcap.part"
    assert recorder.part_path.exists()
    assert not path.exists()
    assert recorder.close() == path
    assert path.exists()
    assert not recorder.part_path.exists()
    recorder.close()  # idempotent


def test_refuses_to_overwrite_and_bad_names(tmp_path: Path) -> None:
    (tmp_path / "x.mcap").write_bytes(b"")
    with pytest.raises(RecordError, match="already exists"):
        Recorder(tmp_path / "x.mcap")
    (tmp_path / "y.mcap.part").write_bytes(b"")
    with pytest.raises(RecordError, match="salvage"):
        Recorder(tmp_path / "y.mcap")
    with pytest.raises(RecordError, match=r"\.mcap"):
        Recorder(tmp_path / "z.bag")


def test_every_channel_registered_even_without_messages(tmp_path: Path) -> None:
    path = tmp_path / "quiet.mcap"
    items = list(SyntheticSession(duration_s=0.5, truth=False, push_s=()).items())
    with Recorder(path) as recorder:
        for item in items:
            if item.kind == "received":
                assert isinstance(item.payload, Received)
                recorder.on_received(item.t_ns, item.payload)
    by_topic, summary = read_all(path)
    topics = {c.topic for c in summary.channels.values()}
    assert topics == {t.topic for t in TOPICS}
    assert (
        summary.statistics.channel_message_counts.get(
            next(c.id for c in summary.channels.values() if c.topic == "/sim/truth"), 0
        )
        == 0
    )
    assert "/sim/truth" not in by_topic
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert channel.message_encoding == "json"
        assert schema.encoding == "jsonschema"
        assert json.loads(schema.data)["title"] == schema.name


def test_telemetry_and_imu_field_by_field(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, items = recorded
    by_topic, _ = read_all(path)
    frames = received(items, Telemetry)
    assert len(by_topic["/telemetry"]) == len(frames) == 4000
    assert len(by_topic["/imu/raw"]) == len(frames)
    x_dot_seen = []
    for (t_ns, rec), (log_time, tel), (imu_time, imu) in zip(
        frames, by_topic["/telemetry"], by_topic["/imu/raw"], strict=True
    ):
        m = rec.message
        assert log_time == imu_time == t_ns
        assert tel["seq"] == imu["seq"] == rec.seq
        assert tel["t_mcu_us"] == imu["t_mcu_us"] == m.t_us
        for name in ("acc_angle_deg", "gyro_rate_dps", "kf_angle_deg", "kf_bias_dps", "u", "J"):
            assert tel[name] == getattr(m, name), name
        for name in ("enc_left", "enc_right", "loop_us", "overruns", "tx_dropped"):
            assert tel[name] == getattr(m, name), name
        assert tel["mode"] == MODE_NAMES[Mode(m.mode)]
        assert tel["fault"] == Fault(m.fault).name.lower()
        assert tel["x_m"] == pytest.approx((m.enc_left + m.enc_right) / 2 * WHEEL_M_PER_COUNT)
        x_dot_seen.append(tel["x_dot_mps"])
        for name in ("ax", "ay", "az", "gx", "gy", "gz"):
            assert imu[name] == getattr(m, name), name
    assert set(by_topic["/telemetry"][0][1]) >= {
        "seq", "t_mcu_us", "acc_angle_deg", "gyro_rate_dps", "kf_angle_deg",
        "kf_bias_dps", "u", "J", "mode",
    }  # fmt: skip
    assert all(math.isfinite(v) for v in x_dot_seen)
    assert any(abs(v) > 0 for v in x_dot_seen)


def test_params_only_for_ok_acks_with_paper_names(
    recorded: tuple[Path, list[SessionItem]],
) -> None:
    path, items = recorded
    by_topic, _ = read_all(path)
    acks = [(t, r) for t, r in received(items, ParamAck) if r.message.status == ParamStatus.OK]
    assert len(acks) == 2
    assert len(received(items, ParamAck)) == 3  # one rejection, not on /params
    assert len(by_topic["/params"]) == 2
    for (t_ns, rec), (log_time, params) in zip(acks, by_topic["/params"], strict=True):
        ack = rec.message
        p = ack.params
        assert log_time == t_ns
        assert params["status"] == "ok"
        assert params["hash"] == ack.param_hash
        assert params["request_id"] == ack.request_id
        assert (params["k1"], params["k2"]) == (p.k_phi, p.k_phidot)
        assert (params["q11"], params["q22"], params["r"]) == (p.q_phi, p.q_phidot, p.r)
        for name in ("kf_q_angle", "kf_q_bias", "kf_r", "loop_hz", "u_max", "wheel_radius_m"):
            assert params[name] == getattr(p, name), name
    assert by_topic["/params"][1][1]["k1"] == pytest.approx(46.5885, rel=1e-6)


def test_link_and_truth_field_by_field(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, items = recorded
    by_topic, _ = read_all(path)
    links = [(i.t_ns, i.payload) for i in items if i.kind == "link"]
    assert len(by_topic["/link"]) == len(links) == 7
    for (t_ns, stats), (log_time, link) in zip(links, by_topic["/link"], strict=True):
        assert isinstance(stats, LinkStats)
        assert log_time == t_ns
        for name in (
            "connected", "frames", "bytes", "frames_per_s", "bytes_per_s", "lost",
            "crc_errors", "framing_errors", "latency_ms_p50", "latency_ms_p99",
            "clock_offset_us", "clock_drift_ppm", "reconnects", "state", "seq_gaps",
            "reboots", "version_errors", "unknown_ids", "latency_ms_max",
        ):  # fmt: skip
            assert link[name] == getattr(stats, name), name
    truths = [(i.t_ns, i.payload) for i in items if i.kind == "truth"]
    assert len(by_topic["/sim/truth"]) == len(truths)
    for (t_ns, truth), (log_time, rec) in zip(truths, by_topic["/sim/truth"], strict=True):
        assert isinstance(truth, SimTruth)
        assert log_time == t_ns
        assert rec == {
            "t_sim_s": truth.t_sim_s,
            "phi_deg": truth.phi_deg,
            "phi_dot_dps": truth.phi_dot_dps,
            "x_m": truth.x_m,
            "x_dot_mps": truth.x_dot_mps,
            "i_left_a": truth.i_left_a,
            "i_right_a": truth.i_right_a,
            "v_batt_v": truth.v_batt_v,
            "u_delivered_n": truth.u_delivered_n,
        }
    assert any(rec["i_left_a"] != 0.0 for _, rec in by_topic["/sim/truth"])


def test_tf_is_decimated_to_50_hz_with_pitch_about_y(
    recorded: tuple[Path, list[SessionItem]],
) -> None:
    path, items = recorded
    by_topic, _ = read_all(path)
    tf = by_topic["/tf"]
    world_base = [m for _, m in tf if m["child_frame_id"] == "base"]
    base_body = [(t, m) for t, m in tf if m["child_frame_id"] == "body"]
    assert len(world_base) == len(base_body) == 8 * 50
    angle_at = {t: r.message.kf_angle_deg for t, r in received(items, Telemetry)}
    for t, m in base_body:
        assert m["parent_frame_id"] == "base"
        q = m["rotation"]
        phi = math.radians(angle_at[t])
        assert q == pytest.approx(
            {"x": 0.0, "y": math.sin(phi / 2), "z": 0.0, "w": math.cos(phi / 2)}
        )
        assert m["timestamp"] == {"sec": t // 10**9, "nsec": t % 10**9}
    for m in world_base:
        assert m["parent_frame_id"] == "world"
        assert m["translation"]["z"] == pytest.approx(Params.defaults().wheel_radius_m)
        assert m["rotation"] == {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}


def test_scene_draws_body_and_wheels(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, items = recorded
    by_topic, _ = read_all(path)
    scenes = by_topic["/scene"]
    assert scenes[0][0] == items[0].t_ns  # the scene comes first
    assert len(scenes) >= 2  # and again on mode changes
    entities = {e["id"]: e for e in scenes[0][1]["entities"]}
    body, wheels = entities["robot/body"], entities["robot/wheels"]
    assert body["frame_id"] == "body"
    assert body["cubes"][0]["size"]["z"] == pytest.approx(0.113)  # the paper's L
    assert wheels["frame_id"] == "base"
    assert len(wheels["cylinders"]) == 2
    radius = Params.defaults().wheel_radius_m
    assert wheels["cylinders"][0]["size"]["x"] == pytest.approx(2 * radius)
    for entity in entities.values():
        for kind in ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts"):
            assert isinstance(entity[kind], list)


def test_log_has_station_and_robot_events(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, items = recorded
    by_topic, _ = read_all(path)
    logs = by_topic["/log"]
    names = [m["name"] for _, m in logs]
    station = [i for i in items if i.kind == "event"]
    for item in station:
        assert isinstance(item.payload, StationEvent)
        matches = [
            m for t, m in logs
            if t == item.t_ns and m["name"] == f"{item.payload.source}.{item.payload.code}"
        ]  # fmt: skip
        assert len(matches) == 1
        assert matches[0]["message"] == item.payload.text
        assert matches[0]["level"] == 2
    assert names.count("robot.hello") == 1  # heartbeats that change nothing are not logged
    # The robot's EVENT frames reach /log as the session's events (one line per fact,
    # tests/station/test_event_lines.py), not a second time from the frame.
    assert not [n for n in names if n in ("robot.mode_change", "robot.fault")]
    assert "robot.command_ack" in names
    rejected = [m for _, m in logs if m["name"] == "robot.param_ack"]
    assert len(rejected) == 1
    assert rejected[0]["level"] == 3
    assert "out_of_bounds" in rejected[0]["message"]
    assert "k_phi" in rejected[0]["message"]  # field index 2
    events = received(items, Event) + received(items, CommandAck)
    assert len(events) == 2
    for _, m in logs:
        assert set(m) == {"timestamp", "level", "message", "name", "file", "line"}
    assert len(received(items, Hello)) == 8


def test_session_metadata_and_overview(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, _ = recorded
    with path.open("rb") as f:
        reader = make_reader(f)
        metadata = {m.name: m.metadata for m in reader.iter_metadata()}
        attachments = {a.name: a for a in reader.iter_attachments()}
    session = metadata["session"]
    assert session["firmware_version"] == "1.2.3"
    assert session["protocol_version"] == str(PROTOCOL_VERSION)
    assert json.loads(session["robot_model"])["L_m"] == 0.113
    assert "station_version" in session
    assert metadata["session_end"]["firmware_version"] == "1.2.3"
    assert metadata["session_end"]["param_hash"] == "0x0badcafe"
    overview = json.loads(attachments["overview.json"].data)
    assert attachments["overview.json"].media_type == "application/json"
    assert overview["format"] == "groundstation.overview"
    assert len(overview["telemetry"]["t_s"]) == 8
    assert sum(overview["telemetry"]["frames"]) == 4000
    assert len(overview["link"]["t_s"]) == 7
    assert [p["k1"] for p in overview["params"]] == pytest.approx([29.6942, 46.5885], rel=1e-6)


def settle_time(times_s: list[float], tilt: list[float], start: float, end: float) -> float | None:
    """Independent oracle: the last entry into |tilt| < 1 before ``end``, held >= 0.5 s."""
    inside = [(t, abs(a) < 1.0) for t, a in zip(times_s, tilt, strict=True) if start <= t < end]
    last_out = max((i for i, (_, ok) in enumerate(inside) if not ok), default=-1)
    if last_out + 1 >= len(inside):
        return None
    entry = inside[last_out + 1][0]
    if inside[-1][0] - entry < 0.5:
        return None
    return entry - start


@pytest.fixture(scope="module")
def recorded_without_truth(
    tmp_path_factory: pytest.TempPathFactory,
) -> tuple[Path, list[SessionItem]]:
    """A real robot's recording: no /sim/truth, the Kalman tilt is the only one."""
    path = tmp_path_factory.mktemp("rec") / "robot.mcap"
    items = record_synthetic(path, SyntheticSession(duration_s=8.0, push_s=(5.0,), truth=False))
    return path, items


@pytest.mark.parametrize("source", ["kf_angle_deg", "sim_truth"])
def test_settling_and_push_recovery_match_an_independent_oracle(
    source: str,
    recorded: tuple[Path, list[SessionItem]],
    recorded_without_truth: tuple[Path, list[SessionItem]],
) -> None:
    # The simulator's truth is the tilt when the recording has it, else the estimate.
    path, items = recorded if source == "sim_truth" else recorded_without_truth
    frames = received(items, Telemetry)
    t0 = items[0].t_ns
    frame_times = [(t - t0) / 1e9 for t, _ in frames]
    armed = [
        t for (t, r) in zip(frame_times, (r for _, r in frames), strict=True) if r.message.mode == 3
    ]
    release = armed[0]
    if source == "sim_truth":
        truth = [(i.t_ns, i.payload) for i in items if i.kind == "truth"]
        assert truth
        times = [(t - t0) / 1e9 for t, _ in truth]
        tilt = [p.phi_deg for _, p in truth]  # type: ignore[union-attr]
    else:
        times = frame_times
        tilt = [r.message.kf_angle_deg for _, r in frames]
    push = next(i.t_ns for i in items if i.kind == "event" and "push" in i.payload.code)  # type: ignore[union-attr]
    push_s = (push - t0) / 1e9
    expected_settle = settle_time(times, tilt, release, push_s)
    expected_recovery = settle_time(times, tilt, push_s, times[-1] + 1e-9)
    assert expected_settle is not None
    assert expected_recovery is not None
    with open_recording(path) as recording:
        overview = recording.overview
        assert overview is not None
        assert not overview.rebuilt
        s = overview.summary
    assert s.tilt_source == source
    assert s.settling_time_s == pytest.approx(expected_settle, abs=1e-6)
    assert len(s.pushes) == 1
    assert s.pushes[0].recovered
    assert s.pushes[0].recovery_time_s == pytest.approx(expected_recovery, abs=1e-6)
    assert s.max_tilt_deg == pytest.approx(
        max(abs(a) for t, a in zip(times, tilt, strict=True) if t >= release)
    )
    assert s.J_end == frames[-1][1].message.J


def test_write_errors_never_reach_the_session(tmp_path: Path) -> None:
    recorder = Recorder(tmp_path / "e.mcap", flush_interval_s=0.05)
    recorder.on_event(1, StationEvent("info", "ui", "x", "y"))
    recorder._file.close()  # the disk goes away under the recorder
    deadline = time.monotonic() + 5.0
    while not recorder.closed and time.monotonic() < deadline:
        time.sleep(0.02)  # the background flush meets the error
    assert recorder.closed
    assert isinstance(recorder.error, ValueError)  # write to a closed file
    recorder.on_event(2, StationEvent("info", "ui", "x", "y"))  # ignored, no raise
    assert recorder.part_path.exists()  # left for salvage
    assert not recorder.path.exists()


def test_overview_decodes_with_the_typed_reader(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, _ = recorded
    with open_recording(path) as recording:
        assert recording.complete
        assert recording.notes == []
        assert recording.topics["/telemetry"].count == 4000
        assert recording.session["firmware_version"] == "1.2.3"
        assert recording.overview is not None
        data = msgspec.json.encode(recording.overview)
    assert json.loads(data)["summary"]["telemetry_frames"] == 4000


def test_hello_logged_again_after_a_reboot(tmp_path: Path) -> None:
    path = tmp_path / "reboot.mcap"
    with Recorder(path) as recorder:
        for seq, uptime in enumerate((1000, 2000, 3000, 50)):
            hello = Hello(1, 1, 2, 3, 0x1234ABCD, 0xDEADBEEF, 500, uptime, 1, 0, 0, 0)
            recorder.on_received(10**18 + seq * 10**9, Received(seq, hello))
    by_topic, _ = read_all(path)
    hellos = [m for _, m in by_topic["/log"] if m["name"] == "robot.hello"]
    assert len(hellos) == 2
    assert "uptime 50 ms" in hellos[1]["message"]
    assert "firmware 1.2.3" in hellos[0]["message"]


def test_indexed_reads_match_the_mcap_library(recorded: tuple[Path, list[SessionItem]]) -> None:
    path, _ = recorded
    with path.open("rb") as f:
        reference = [
            (channel.topic, message.log_time, message.data)
            for _s, channel, message in make_reader(f).iter_messages()
        ]
    with open_recording(path) as recording:
        ours = [(m.topic, m.log_time_ns, m.raw) for m in recording.messages()]
        assert sorted(ours) == sorted(reference)
        assert [t for _, t, _ in ours] == sorted(t for _, t, _ in ours)
        start = recording.start_ns + 2_500_000_000
        end = start + 1_000_000_000
        window = list(recording.messages(["/telemetry", "/log"], start_ns=start, end_ns=end))
    expected = [r for r in reference if r[0] in {"/telemetry", "/log"} and start <= r[1] < end]
    assert sorted((m.topic, m.log_time_ns, m.raw) for m in window) == sorted(expected)
    assert len([m for m in window if m.topic == "/telemetry"]) == 500
    assert all(m.data is not None for m in window)


def test_nan_frames_do_not_break_the_overview(tmp_path: Path) -> None:
    path = tmp_path / "nan.mcap"
    nan = float("nan")
    with Recorder(path) as recorder:
        for i in range(1500):
            bad = 500 <= i < 1000  # the whole second bin is NaN, the third one partly
            angle = nan if bad or (i % 7 == 0 and i > 1000) else 0.5
            telemetry = Telemetry(
                i * 2000, 0, 0, 16384, 0, 0, 0, angle, 0.0, angle, 0.0, 0, 0,
                nan if bad else 0.1, nan if bad else float(i), int(Mode.ARMED), 0, 800, 0, 0,
            )  # fmt: skip
            recorder.on_received(10**18 + i * 2_000_000, Received(i, telemetry))
        stats = LinkStats(True, 1, 1, nan, 1.0, 0, 0, 0, float("inf"), 1.0, 0.0, 0.0, 0)
        recorder.on_link_stats(10**18 + 2 * 10**9, stats)
    with open_recording(path) as recording:
        assert recording.notes == []
        overview = recording.overview
        assert overview is not None
        assert overview.telemetry.t_s == [0.0, 2.0]  # the all-NaN bin is left out
        assert overview.telemetry.angle_deg_max == [0.5, 0.5]
        assert overview.link.t_s == []  # a non-finite sample is left out
        assert overview.summary.link_lost == 0
        assert overview.summary.max_tilt_deg == 0.5
        values = [m.data for m in recording.messages(["/telemetry"])]
    assert values[600] is not None
    assert values[600]["u"] is None  # msgspec writes NaN as null


def test_drift_per_armed_stretch_matches_the_encoders(
    recorded: tuple[Path, list[SessionItem]],
) -> None:
    path, items = recorded
    frames = [r.message for _, r in received(items, Telemetry)]
    x = [(m.enc_left + m.enc_right) * 0.5 * WHEEL_M_PER_COUNT for m in frames]
    armed_x = [xi for xi, m in zip(x, frames, strict=True) if m.mode == Mode.ARMED]
    assert len(armed_x) > 100
    expected_drift = armed_x[-1] - armed_x[0]
    expected_away = max(abs(xi - armed_x[0]) for xi in armed_x)
    assert abs(expected_drift) > 1e-3  # the synthetic robot does move
    with open_recording(path) as recording:
        live = recording.overview
        assert live is not None
        recording.overview = None  # as a file without the attachment: rebuilt from /telemetry
        rebuilt = recording.load_overview()
        assert rebuilt is not None and rebuilt.rebuilt
    for overview in (live, rebuilt):
        (drift,) = overview.summary.drifts
        assert drift.start_x_m == pytest.approx(armed_x[0], abs=1e-9)
        assert drift.drift_m == pytest.approx(expected_drift, abs=1e-9)
        assert drift.max_away_m == pytest.approx(expected_away, abs=1e-9)
        assert drift.ended == "end"
    with open_recording(path) as recording:
        lines = summarize(recording).lines()
    assert any(
        line.startswith("drift") and f"{expected_drift * 100:+.1f} cm" in line for line in lines
    )
