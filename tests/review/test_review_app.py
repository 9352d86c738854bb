"""The review page's logic without a browser: bad files, actions, the CLI's one-line errors."""

from __future__ import annotations

import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from groundstation.review import open_review
from groundstation.ui.review.run import ReviewStation
from groundstation.ui.server import UiError
from tests.record.test_bad_files import foreign_file


def run_cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [sys.executable, "-m", "groundstation", *args],
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )


def tick(app, t_s: float) -> None:
    app.stop()  # no race with the page's own update thread: the test drives the ticks
    app.seek(t_s)
    app._next_plot = 0.0  # a loaded machine may have slowed the plot rate: plot now
    app._tick(time.monotonic(), 0.0)


def test_actions_on_a_recording(pair):
    a, b = pair
    with ReviewStation(a.path, compare=b.path, http_port=0) as st:
        app = st.app
        tick(app, 3.0)
        assert "**t** = 3.000 s" in app.status_md.content and "armed" in app.status_md.content
        assert app.window is not None and app.window.t_s == 3.0
        assert app.step_event(+1) == pytest.approx(6.0)  # the push
        assert app.step_event(-1) == pytest.approx(2.75)  # the rejected gains (a warning)
        assert app.seek(float("nan")) == pytest.approx(2.75)  # refused: unchanged
        assert app.seek(1e9) == pytest.approx(a.t_s[-1])  # clamped to the end
        app.wi_from.value, app.wi_to.value = 4.0, 2.0
        assert "empty" in app.run_whatif()
        app.wi_from.value, app.wi_to.value = 2.0, 4.0
        app.wi_q_angle.value = -1.0
        assert "Refused" in app.run_whatif()
        app.wi_q_angle.value = 0.001
        assert "NIS mean" in app.run_whatif()
        name, png = app.plot_png("what-if")
        assert name.endswith(".png") and png[:4] == b"\x89PNG"
        app.ex_from.value, app.ex_to.value = 2.0, 3.0
        name, data = app.export_csv(["/telemetry"])
        assert name.endswith(".csv") and data.decode().count("\n") == 1 + 500
        tick(app, 5.0)
        name, png = app.plot_png("tilt")
        assert "tilt" in name and png[:4] == b"\x89PNG"


def test_foreign_and_truncated_files_open_with_notes(tmp_path, pair):
    foreign = foreign_file(tmp_path / "other.mcap")
    with ReviewStation(foreign, http_port=0) as st:
        app = st.app
        tick(app, 0.5)
        assert "no telemetry" in app.status_md.content
        assert app.events == []
        assert app.window is None
        assert any("not a groundstation recording" in n for n in st.review.recording.notes)
    part = tmp_path / "cut.mcap.part"
    data = pair[0].path.read_bytes()
    part.write_bytes(data[: len(data) // 2])
    with ReviewStation(part, http_port=0) as st:
        assert not st.review.recording.complete
        assert any("unfinished" in n for n in st.review.recording.notes)
        tick(st.app, 1.0)
        assert "armed" in st.app.status_md.content


def test_a_busy_port_fails_before_anything_is_served(pair):
    with ReviewStation(pair[0].path, http_port=0) as st, pytest.raises(UiError, match="busy"):
        ReviewStation(pair[0].path, http_port=st.address.port)


def test_replay_and_sweep_errors_are_one_line(tmp_path, capsys):
    from groundstation.cli import main

    empty = tmp_path / "empty.mcap"
    empty.write_bytes(b"")
    result = run_cli("replay", str(tmp_path / "missing.mcap"))  # the real process, once
    assert result.returncode == 1
    assert result.stderr.strip().splitlines() == [
        f"groundstation: {tmp_path / 'missing.mcap'}: no such file"
    ]
    for args, code in (
        (["replay", str(empty)], 1),
        (["replay", str(empty), "--align", "middle"], 2),
        (["sweep", "--q11", "1650,abc"], 1),
        (["sweep", "--paper", "--r", "3"], 1),
        (["sweep", "--duration", "2", "--push-at", "5"], 1),
    ):
        with pytest.raises(SystemExit) as exit_info:
            main(args)
        assert exit_info.value.code == code, args
        lines = capsys.readouterr().err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("groundstation: "), lines


def test_review_file_is_closed_with_the_station(pair, tmp_path):
    copy = tmp_path / "copy.mcap"
    shutil.copy(pair[0].path, copy)
    st = ReviewStation(copy, http_port=0)
    review = st.review
    st.close()
    assert review is not None and review.recording._file.closed
    with open_review(copy) as again:
        assert again.duration_s == pytest.approx(pair[0].t_s[-1])


def test_bench_logic_on_a_small_file(tmp_path):
    import importlib.util

    spec = importlib.util.spec_from_file_location(
        "review_speed", Path(__file__).parents[2] / "bench" / "review_speed.py"
    )
    assert spec is not None and spec.loader is not None
    bench = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(bench)
    path = bench.generate(tmp_path / "small.mcap", 20.0)
    with open_review(path) as review:
        summary = review.summary()
        # Open + summary read no message: everything came from the summary and attachment.
        assert review.reads == 0 and not review.overview.rebuilt
        assert summary.duration_s == pytest.approx(20.0, abs=0.01)
        assert summary.topics["/telemetry"] == 10_000
        frame = review.frame_at(12.3449)
        assert review.reads == 1  # a seek is one narrow read
        assert frame.t_s == pytest.approx(12.344, abs=1e-6)
    m = bench.measure(path, repeats=2, seeks=5)
    assert set(bench.TARGETS_MS) <= set(m)
    assert all(v > 0 for v in m.values())
