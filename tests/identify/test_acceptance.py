"""Identification on the real firmware in simavr: a robot unlike the paper's, identified.

The robot (tests/robots/ident_heavy.toml) differs from paper.toml by 40-75 % in its
masses, centre-of-mass height and inertia; a 20 s identification run is recorded and
fitted, the fit is written back as a robot file, and the gains designed from that file
balance the real (simulated) robot and recover a 1 rad/s push.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from pathlib import Path

import pytest

from groundstation.design.model import wheeled_model
from groundstation.identify import IdentifyError, fit_plant, load_session
from groundstation.identify.command import run_identify_command
from groundstation.robot import Robot, load_robot
from tests.identify.balance import push_under_designed_gains

pytestmark = [pytest.mark.sim, pytest.mark.slow]

SEEDS = (1, 2, 3)


def _relative_errors(fit_a21: float, fit_b2: float, robot: Robot) -> tuple[float, float]:
    model = wheeled_model(robot, 2)
    return fit_a21 / float(model.A[1, 0]) - 1.0, fit_b2 / float(model.B[1, 0]) - 1.0


def test_identify_prints_a21_b2_with_uncertainty_and_a_held_out_validation(
    ident_recording: Callable[[int], Path],
    ident_robot: Robot,
    tmp_path: Path,
    capsys: pytest.CaptureFixture[str],
) -> None:
    recording = ident_recording(2)
    out = tmp_path / "identified.toml"
    run_identify_command(recording, as_json=True, write_robot=out, plot=True)
    result = json.loads(capsys.readouterr().out)
    a_err, b_err = _relative_errors(result["a21"], result["b2"], ident_robot)
    # Measured (seed 2): a21 +4.5 %, b2 -3.5 %, held-out R^2 0.99 (see the package README).
    assert abs(a_err) < 0.10, result
    assert abs(b_err) < 0.10, result
    assert 0.0 < result["a21_std"] < 0.15 * result["a21"]
    assert 0.0 < result["b2_std"] < 0.15 * result["b2"]
    assert result["excitation"] == "prbs+pushes"
    assert result["validation_r2"] > 0.95
    assert result["validation_windows"] > 50
    # The drive's Coulomb friction at the wheels: 2 eta G T_c / r = 2.82 N in the file.
    assert result["coulomb_n"] == pytest.approx(2.82, rel=0.05)
    written = load_robot(out)
    model = wheeled_model(written, 2)
    assert float(model.A[1, 0]) == pytest.approx(result["a21"], rel=1e-4)
    assert float(model.B[1, 0]) == pytest.approx(result["b2"], rel=1e-4)
    png = out.with_suffix(".png")
    assert result["plot"] == str(png)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


def test_a21_and_b2_within_10_percent_on_every_seed(
    ident_recording: Callable[[int], Path], ident_robot: Robot
) -> None:
    errors = []
    for seed in SEEDS:
        try:
            fit = fit_plant(load_session(ident_recording(seed)))
        except IdentifyError as exc:
            errors.append((seed, str(exc)))
            continue
        a_err, b_err = _relative_errors(fit.a21, fit.b2, ident_robot)
        if abs(a_err) >= 0.10 or abs(b_err) >= 0.10:
            errors.append((seed, f"a21 {a_err:+.1%}, b2 {b_err:+.1%}"))
    assert not errors, errors


def test_gains_designed_from_the_identified_file_balance_the_robot_and_recover_a_push(
    ident_recording: Callable[[int], Path],
    ident_robot: Robot,
    tmp_path: Path,
) -> None:
    from groundstation.identify import write_identified_robot

    fit = fit_plant(load_session(ident_recording(2)))
    identified = write_identified_robot(
        ident_robot, fit.a21, fit.b2, fit.coulomb_motor_n_m, tmp_path / "identified.toml"
    )
    push = {"push_rad_s": 1.0, "push_at_s": 4.0, "end_s": 18.0}
    result = push_under_designed_gains(ident_robot, identified, **push)
    assert (result.final_mode, result.final_fault) == ("armed", "none"), result
    assert result.recovery_s is not None, result
    # The file's own gains, for scale: its stiff position hold leans the robot back to
    # where it was pushed from for seconds (measured: 7.3-8.2 s to |tilt| < 1 deg for good).
    own = push_under_designed_gains(ident_robot, ident_robot, **push)
    assert own.recovery_s is not None, own
    assert result.recovery_s < 1.5 * own.recovery_s, (result, own)
    assert result.max_tilt_after_deg < 1.5 * own.max_tilt_after_deg, (result, own)
