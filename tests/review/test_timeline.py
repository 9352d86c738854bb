import csv
import io
import struct
import zlib

import numpy as np
import pytest
from filterpy.kalman import KalmanFilter

from groundstation.design.kalman_preview import KalmanTuning
from groundstation.errors import DesignError, RecordError
from groundstation.record.synthetic import SyntheticSession
from groundstation.review import (
    CompareAlignment,
    aligned_window,
    open_review,
    range_csv,
    timeline_events,
    what_if,
)
from groundstation.review.png import PlotSeries, plot_png
from groundstation.review.timeline import BUCKET_S
from tests.review.helpers import record


@pytest.fixture(scope="module")
def written(tmp_path_factory):
    path = tmp_path_factory.mktemp("review") / "a.mcap"
    return record(path, SyntheticSession(duration_s=12.0, release_s=1.0, push_s=(6.0,), seed=3))


def test_window_holds_exactly_the_frames_written_in_the_range(written):
    with open_review(written.path) as review:
        assert review.t0_ns == written.t0_ns
        w = review.window(2.3, 7.9)
        sel = (written.t_s >= 2.3) & (written.t_s < 7.9)
        assert w.size == int(sel.sum()) == round(5.6 * 500)
        np.testing.assert_allclose(w.t_s, written.t_s[sel], atol=1e-9)
        np.testing.assert_array_equal(w.col("kf_angle_deg"), written.kf_angle_deg[sel])
        np.testing.assert_array_equal(w.col("acc_angle_deg"), written.acc_angle_deg[sel])
        np.testing.assert_allclose(w.t_mcu_s, written.t_mcu_s[sel], atol=1e-9)
        assert list(w.mode) == [written.mode[i] for i in np.flatnonzero(sel)]
        # Truth is in the same range (one sample per frame in the synthetic session).
        assert w.truth_t_s.size == w.size
        # Empty and out-of-range windows are empty, not errors.
        assert review.window(50.0, 60.0).size == 0
        assert review.window(-5.0, 0.01).size == 5


def test_window_reads_only_new_buckets_when_it_slides(written):
    with open_review(written.path) as review:
        review.window(0.0, 10.0)
        reads = review.reads
        assert reads == round(10.0 / BUCKET_S)
        review.window(0.5, 10.5)  # slid by half a second: one new bucket
        assert review.reads == reads + 1
        review.window(3.0, 4.0)
        assert review.reads == reads + 1


@pytest.mark.parametrize("t", [0.0, 0.0011, 3.3, 6.001, 11.0, 11.998, 40.0])
def test_seek_finds_the_nearest_frame(written, t):
    with open_review(written.path) as review:
        frame = review.frame_at(t)
        target = min(max(t, 0.0), review.duration_s)
        i = int(np.argmin(np.abs(written.t_s - target)))
        assert frame.t_s == pytest.approx(written.t_s[i], abs=1e-9)
        assert frame.values["kf_angle_deg"] == written.kf_angle_deg[i]
        assert frame.values["t_mcu_s"] == pytest.approx(written.t_mcu_s[i])
        assert frame.mode == ("armed" if written.mode[i] == 3 else "ready")
        assert frame.truth_phi_deg is not None


def test_jump_list_has_arm_params_and_push(written):
    with open_review(written.path) as review:
        events = timeline_events(review.overview, review.overview_offset_s())
    kinds = [(e.kind, round(e.t_s, 3)) for e in events]
    assert ("arm", 1.0) in kinds
    assert ("push", 6.0) in kinds
    assert ("params", 2.5) in kinds  # the synthetic session applies new gains at 2.5 s
    assert [e.t_s for e in events] == sorted(e.t_s for e in events)
    params = [e for e in events if e.kind == "params"]
    assert "46.5885" in params[-1].label


def test_compare_aligns_the_releases(tmp_path, written):
    other = record(
        tmp_path / "b.mcap",
        SyntheticSession(
            duration_s=12.0,
            release_s=2.5,
            push_s=(7.0,),
            seed=3,
            t0_ns=written.t0_ns + 3_600 * 10**9,
        ),
    )
    with open_review(written.path) as a, open_review(other.path) as b:
        alignment = CompareAlignment.from_files(a, b)
        assert alignment.align == "release"
        assert alignment.offset_s == pytest.approx(1.0 - 2.5)
        w = aligned_window(b, alignment, 0.0, 6.0)
        direct = b.window(1.5, 7.5)
        np.testing.assert_allclose(w.t_s, direct.t_s - 1.5, atol=1e-9)
        np.testing.assert_array_equal(w.col("kf_angle_deg"), direct.col("kf_angle_deg"))
        # The first armed frame of both files now sits at the same time.
        wa = a.window(0.0, 6.0)
        t_arm_a = wa.t_s[np.flatnonzero(wa.mode == 3)[0]]
        t_arm_b = w.t_s[np.flatnonzero(w.mode == 3)[0]]
        assert t_arm_b == pytest.approx(t_arm_a, abs=0.0021)
        start = CompareAlignment.from_files(a, b, "start")
        assert start.offset_s == 0.0
        with pytest.raises(RecordError, match="unknown alignment"):
            CompareAlignment.from_files(a, b, "middle")  # type: ignore[arg-type]


def test_what_if_equals_a_direct_filterpy_run(written):
    tuning = KalmanTuning(q_angle=0.01, q_bias=0.03, r=2.0)
    with open_review(written.path) as review:
        result = what_if(review, 2.0, 5.0, tuning)
    sel = (written.t_s >= 2.0) & (written.t_s < 5.0)
    acc = written.acc_angle_deg[sel]
    gyro = written.gyro_rate_dps[sel]
    t = written.t_mcu_s[sel]
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.array([[written.kf_angle_deg[sel][0]], [written.kf_bias_dps[sel][0]]])
    kf.P = np.zeros((2, 2))
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[2.0]])
    dts = np.diff(t)
    dts = np.concatenate([dts[:1], dts])
    angles = []
    for k in range(acc.size):
        dt = dts[k]
        kf.predict(
            u=gyro[k],
            B=np.array([[dt], [0.0]]),
            F=np.array([[1.0, -dt], [0.0, 1.0]]),
            Q=np.diag([0.01 * dt, 0.03 * dt]),
        )
        kf.update(acc[k])
        angles.append(kf.x[0, 0])
    np.testing.assert_allclose(result.preview.angle_deg, angles, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(result.robot_angle_deg, written.kf_angle_deg[sel])
    assert result.preview.stats.count == acc.size == 1500
    rms = np.sqrt(np.mean((np.array(angles) - written.kf_angle_deg[sel]) ** 2))
    assert result.preview.rms_vs_robot_deg == pytest.approx(rms)
    assert "NIS mean" in result.markdown()


def test_what_if_refuses_empty_and_too_long_ranges(written):
    tuning = KalmanTuning(q_angle=0.001, q_bias=0.003, r=1.0)
    with open_review(written.path) as review:
        with pytest.raises(DesignError, match="empty"):
            what_if(review, 3.0, 3.0, tuning)
        with pytest.raises(DesignError, match="at most"):
            what_if(review, 0.0, 1000.0, tuning)
        with pytest.raises(DesignError, match="usable frames"):
            what_if(review, 30.0, 40.0, tuning)
    with pytest.raises(DesignError):
        KalmanTuning(q_angle=-1.0, q_bias=0.003, r=1.0)


def test_csv_export_of_a_range(written):
    with open_review(written.path) as review:
        export = range_csv(review, 4.0, 4.5)
        rows = list(csv.DictReader(io.StringIO(export.data.decode())))
        sel = (written.t_s >= 4.0) & (written.t_s < 4.5)
        assert export.rows == {"/telemetry": int(sel.sum())} and len(rows) == 250
        assert export.name.endswith("telemetry.csv")
        assert [float(r["kf_angle_deg"]) for r in rows] == list(written.kf_angle_deg[sel])
        assert [float(r["t_s"]) for r in rows] == pytest.approx(list(written.t_s[sel]), abs=1e-6)
        assert {r["mode"] for r in rows} == {"armed"}
        both = range_csv(review, 4.0, 4.5, ["/telemetry", "/sim/truth"])
        assert both.name.endswith(".zip") and both.rows == {"/telemetry": 250, "/sim/truth": 250}
        with pytest.raises(RecordError, match="no topic"):
            range_csv(review, 4.0, 4.5, ["/nope"])
        with pytest.raises(RecordError, match="empty"):
            range_csv(review, 4.5, 4.0)


def _png_chunks(data: bytes):
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos = 8
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        kind = data[pos + 4 : pos + 8]
        body = data[pos + 8 : pos + 8 + n]
        (crc,) = struct.unpack(">I", data[pos + 8 + n : pos + 12 + n])
        assert zlib.crc32(kind + body) & 0xFFFFFFFF == crc
        yield kind, body
        pos += 12 + n


def test_png_is_a_valid_image_with_the_lines_drawn():
    t = np.linspace(0.0, 10.0, 400)
    png = plot_png(
        t, [PlotSeries("sin", np.sin(t), "#ff0000")], title="TEST", width=300, height=150
    )
    chunks = dict(_png_chunks(png))
    w, h, depth, color_type = struct.unpack(">IIBB", chunks[b"IHDR"][:10])
    assert (w, h, depth, color_type) == (300, 150, 8, 2)
    assert chunks[b"tEXt"] == b"Title\x00TEST"
    raw = np.frombuffer(zlib.decompress(chunks[b"IDAT"]), dtype=np.uint8).reshape(h, 1 + 3 * w)
    assert (raw[:, 0] == 0).all()
    pixels = raw[:, 1:].reshape(h, w, 3)
    red = (pixels[..., 0] == 255) & (pixels[..., 1] == 0) & (pixels[..., 2] == 0)
    # The curve spans the plot's width, one connected line (every column has red).
    cols = np.flatnonzero(red[: h - 40].any(axis=0))
    assert cols.min() <= 72 and cols.max() >= 288
    assert np.all(np.diff(cols) == 1)
