import csv
import io
import math

import numpy as np
import pytest

from groundstation.design.lqr import design_lqr
from groundstation.design.robot_design import design_for_robot
from groundstation.errors import DesignError
from groundstation.review import open_review
from groundstation.review.commands import candidates_from_options, run_sweep_command, tilt_png
from groundstation.review.sweep import (
    PAPER_CANDIDATES,
    Candidate,
    SweepConfig,
    csv_text,
    markdown_table,
    run_sweep,
    svg_plot,
)
from groundstation.robot import load_robot

# Tables 2 and 3 of the paper: (Q11, Q22, R) -> (K1, K2).
PAPER_K = {
    (1650, 25, 1): (46.5885, 6.2051),
    (1700, 30, 1): (47.1937, 6.6090),
    (1750, 35, 1): (47.7903, 6.9894),
    (1650, 25, 2): (34.8470, 4.7540),
    (1650, 25, 3): (29.6942, 4.1158),
}


def test_grid_is_the_cartesian_product_and_paper_has_the_five_rows():
    grid = candidates_from_options("1650,1700,1750", "25,30,35", "1,2,3", paper=False)
    assert len(grid) == 27
    assert len(set(grid)) == 27
    assert grid[0] == Candidate(1650, 25, 1) and grid[-1] == Candidate(1750, 35, 3)
    paper = candidates_from_options(None, None, None, paper=True)
    assert [(c.q11, c.q22, c.r) for c in paper] == list(PAPER_K)
    assert paper == list(PAPER_CANDIDATES)
    for c in paper:
        k = design_lqr((c.q11, c.q22), c.r).K
        assert k == pytest.approx(PAPER_K[(c.q11, c.q22, c.r)], abs=5e-5)
    with pytest.raises(DesignError, match="not a number"):
        candidates_from_options("1650,x", None, None, paper=False)
    with pytest.raises(DesignError, match="drop"):
        candidates_from_options("1650", None, None, paper=True)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"duration_s": 0.1}, "duration"),
        ({"push_at_s": 40.0}, "inside the run"),
        ({"push_rad_s": math.nan}, "push"),
        ({"tilt_deg": 25.0}, "arms within"),
    ],
)
def test_bad_sweep_settings_are_refused_before_anything_runs(tmp_path, changes, match):
    config = SweepConfig(out_dir=tmp_path / "out", **changes)
    with pytest.raises(DesignError, match=match):
        run_sweep([Candidate(1650, 25, 3)], config)
    assert not (tmp_path / "out").exists()


@pytest.mark.sim
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_sweep_on_the_simulated_robot(tmp_path, capsys):
    # The paper's experiment: its cart-pendulum pushed by an exact force, its designs.
    candidates = [Candidate(1650, 25, 3), Candidate(1650, 25, 1)]
    config = SweepConfig(
        out_dir=tmp_path,
        duration_s=3.0,
        push_at_s=1.5,
        push_rad_s=3.0,
        motor_model="ideal_force",
    )
    rows = run_sweep_command(candidates, config)
    assert [r.candidate for r in rows] == candidates
    for row in rows:
        design = design_lqr((row.candidate.q11, row.candidate.q22), row.candidate.r)
        # The robot file states I = 0.003639165 where the paper computes m L^2: 1e-15 apart.
        assert (row.k1, row.k2) == pytest.approx(design.K, rel=1e-12)
        assert row.J is not None and math.isfinite(row.J) and row.J > 0
        # The firmware of this build can fault (OVERRUN) on a loaded host: the row then says
        # so, and J still covers the armed time.
        assert row.outcome == "ok" or row.outcome.startswith("fault"), row.outcome
        if row.outcome == "ok":
            assert row.push_t_s == pytest.approx(1.5, abs=0.1)  # the push landed when scripted
        assert row.file is not None and row.file.exists()
        with open_review(row.file) as review:
            # The recording holds what ran: the gains as applied, the push, truth.
            overview = review.overview
            assert overview is not None
            assert overview.params[-1].k1 == pytest.approx(row.k1, rel=1e-6)  # f32 on the wire
            assert any(e.name == "sim.push" for e in overview.events) == (row.push_t_s is not None)
            assert review.has_truth
            assert review.recording.session["sweep_candidate"]
    # Stronger weight on u (R=3) means smaller gains and more cost from the tilt.
    assert rows[0].k1 < rows[1].k1
    out = capsys.readouterr().out
    table, csv_part = out.split("\n\n", 1)
    assert table.count("\n") == 3  # header, rule, 2 rows
    assert "| 1650 | 25 | 3 | 29.6942 | 4.1158 |" in table
    parsed = list(csv.DictReader(io.StringIO(csv_part)))
    assert [float(p["k1"]) for p in parsed] == [r.k1 for r in rows]
    assert [float(p["J"]) for p in parsed] == [r.J for r in rows]
    for name in ("sweep.md", "sweep.csv", "sweep.svg", "sweep_tilt.png"):
        assert (tmp_path / name).stat().st_size > 100
    assert (tmp_path / "sweep.md").read_text().strip() == markdown_table(rows)
    assert (tmp_path / "sweep.csv").read_text() == csv_text(rows)
    svg = svg_plot(rows)
    assert svg.startswith("<svg") and svg.count("<polyline") == 4  # 2 runs x (tilt, J)
    assert tilt_png(rows)[:8] == b"\x89PNG\r\n\x1a\n"


@pytest.mark.sim
@pytest.mark.slow
@pytest.mark.timeout(240)
def test_a_sweep_of_the_dc_robot_designs_on_its_wheeled_model(tmp_path):
    robot = load_robot()
    config = SweepConfig(out_dir=tmp_path, duration_s=3.0, push_at_s=1.5, push_rad_s=1.0)
    (row,) = run_sweep([Candidate(robot.control.q11, robot.control.q22, robot.control.r)], config)
    assert (row.k1, row.k2) == design_for_robot(robot).K
    assert (row.k1, row.k2) != pytest.approx(PAPER_K[(1650, 25, 3)], rel=1e-3)
    assert row.outcome == "ok", row.outcome
    assert row.push_recovery_s is not None
    with open_review(row.file) as review:
        assert review.recording.sim["motor_model"] == "dc"
        assert review.recording.robot["name"] == "paper"


def test_first_settle_is_the_first_stretch_held_half_a_second():
    from groundstation.review.sweep import first_settle_s

    t = np.arange(0.0, 5.0, 0.002)
    angle = np.where(t < 0.8, 5.0, 0.2)  # in band from 0.8 s ...
    angle[(t > 1.0) & (t < 1.1)] = 2.0  # ... out again after 0.2 s (too short) ...
    angle[t > 4.0] = 3.0  # ... and it drifts away at the end
    assert first_settle_s(t, angle) == pytest.approx(1.1, abs=0.003)
    assert first_settle_s(t, np.full(t.shape, 2.0)) is None
    assert first_settle_s(t[:0], angle[:0]) is None
