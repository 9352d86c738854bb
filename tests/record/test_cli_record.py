"""``inspect``, ``export`` on a recorded session, through the real command line."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

from groundstation.record import open_recording
from groundstation.record._schemas import TOPICS
from groundstation.record.export import topic_file_name
from groundstation.record.synthetic import SyntheticSession

from .helpers import ROOT, record_synthetic, verify_with_node


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
        cwd=ROOT,
    )


@pytest.fixture(scope="module")
def session_file(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("cli") / "run.mcap"
    record_synthetic(path, SyntheticSession(duration_s=6.0, push_s=(4.0,)))
    return path


def test_inspect_json_has_every_number(session_file: Path) -> None:
    result = run_cli("inspect", str(session_file), "--json")
    assert result.returncode == 0, result.stderr
    report = json.loads(result.stdout)
    with open_recording(session_file) as recording:
        assert report["duration_s"] == pytest.approx(recording.duration_s)
        assert report["topics"] == {t: i.count for t, i in recording.topics.items()}
        overview = recording.overview
        assert overview is not None
    assert report["complete"] is True
    assert report["firmware_version"] == "1.2.3"
    assert report["frames_lost"] == 0
    assert report["frames_lost_source"] == "link"
    assert report["crc_errors"] == 0
    assert report["param_change_count"] == 2
    assert report["param_changes"][1]["k1"] == pytest.approx(46.5885, rel=1e-6)
    assert report["J_end"] == overview.summary.J_end
    assert report["settling_time_s"] == overview.summary.settling_time_s
    assert report["settling_time_s"] > 0
    assert report["max_tilt_deg"] == pytest.approx(overview.summary.max_tilt_deg)
    assert report["push_count"] == 1
    assert report["pushes_recovered"] == 1
    assert report["push_recoveries"][0]["t_s"] == pytest.approx(4.0, abs=0.01)
    assert "settling_time_s" in report["definitions"]
    assert report["notes"] == []


def test_inspect_text(session_file: Path) -> None:
    result = run_cli("inspect", str(session_file))
    assert result.returncode == 0, result.stderr
    text = result.stdout
    for label in ("settling time", "max tilt", "J at the end", "frames lost", "pushes"):
        assert label in text
    assert "recovered 1" in text


def test_export_writes_a_csv_per_topic_with_every_row(session_file: Path, tmp_path: Path) -> None:
    out = tmp_path / "csv"
    result = run_cli("export", str(session_file), "--csv", str(out))
    assert result.returncode == 0, result.stderr
    with open_recording(session_file) as recording:
        counts = {t: i.count for t, i in recording.topics.items() if i.count}
    files = {p.name for p in out.iterdir()}
    assert files == {topic_file_name(t) for t in counts}
    for topic, count in counts.items():
        with (out / topic_file_name(topic)).open(newline="") as f:
            rows = list(csv.DictReader(f))
        assert len(rows) == count, topic
        assert rows[0]["log_time_ns"].isdigit()
    with (out / "telemetry.csv").open(newline="") as f:
        header = next(csv.reader(f))
    assert header[:4] == ["log_time_ns", "t_s", "seq", "t_mcu_us"]
    assert {"kf_angle_deg", "u", "J", "mode"} <= set(header)
    with (out / "tf.csv").open(newline="") as f:
        header = next(csv.reader(f))
    assert "rotation.y" in header
    assert "translation.x" in header


def test_node_reader_sees_every_message_and_valid_schemas(session_file: Path) -> None:
    node = verify_with_node(session_file)
    assert node["errors"] == []
    with open_recording(session_file) as recording:
        expected = {t: i.count for t, i in recording.topics.items()}
    assert {t: v["count"] for t, v in node["topics"].items()} == expected
    assert node["statistics"]["perChannel"] == {t: n for t, n in expected.items() if n}
    assert node["messages"] == sum(expected.values())
    schemas = {t: v["schemaName"] for t, v in node["topics"].items()}
    assert schemas == {t.topic: t.schema_name for t in TOPICS}
    assert schemas["/tf"] == "foxglove.FrameTransform"
    assert schemas["/log"] == "foxglove.Log"
    assert schemas["/scene"] == "foxglove.SceneUpdate"
    assert all(v["schemaEncoding"] == "jsonschema" for v in node["topics"].values())
    assert all(v["messageEncoding"] == "json" for v in node["topics"].values())
    assert node["metadata"] == ["session", "session_end"]
    assert [a["name"] for a in node["attachments"]] == ["overview.json"]


def test_node_validator_catches_a_schema_violation(tmp_path: Path) -> None:
    from mcap.writer import Writer

    from groundstation.record._schemas import schema_bytes

    path = tmp_path / "bad.mcap"
    with path.open("wb") as f:
        writer = Writer(f)
        writer.start()
        schema = writer.register_schema(
            "foxglove.FrameTransform", "jsonschema", schema_bytes("foxglove.FrameTransform")
        )
        channel = writer.register_channel("/tf", "json", schema)
        bad = {"timestamp": {"sec": 1, "nsec": 2}, "parent_frame_id": "a", "child_frame_id": 3}
        writer.add_message(channel, 1, json.dumps(bad).encode(), 1)
        writer.finish()
    node = verify_with_node(path)
    assert any("child_frame_id" in e for e in node["errors"])
    assert any("missing translation" in e for e in node["errors"])
