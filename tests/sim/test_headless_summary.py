"""The headless summary and ``inspect`` of its recording say the same numbers, and what they are.

Both come from one definition (``record/overview.py``) on one source (the
robot's Kalman tilt in the recording): the real firmware in simavr, the run's
MCAP file read back.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from groundstation.record import open_recording
from groundstation.record.commands import run_inspect_command
from groundstation.record.summary import summarize
from groundstation.sim.headless import Push, run_headless

pytestmark = [pytest.mark.sim, pytest.mark.timeout(300)]


def test_headless_and_inspect_agree_on_every_number(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    record = tmp_path / "run.mcap"
    headless = run_headless(
        duration_s=9.0, pushes=[Push(6.0, 1.0)], seed=1, fast=True, record=record
    )
    with open_recording(record) as recording:
        inspected = summarize(recording)

    assert headless.settling_time_s == inspected.settling_time_s
    assert headless.settling_time_s is not None
    assert headless.max_tilt_after_settling_deg == inspected.steady_tilt_deg
    assert headless.max_tilt_after_settling_deg is not None
    assert headless.max_tilt_after_settling_deg < 1.0
    assert len(headless.pushes) == inspected.push_count == 1
    (push,) = headless.pushes
    (recovery,) = inspected.push_recoveries
    assert push.recovery_s == recovery["recovery_time_s"]
    assert push.max_tilt_deg == recovery["max_tilt_deg"]
    assert push.recovery_s is not None and push.max_tilt_deg > 1.0

    lines = headless.lines()
    run_inspect_command(record, as_json=False)
    inspect_text = capsys.readouterr().out
    # The same figures, as printed, in both outputs.
    recovered = f"recovered in {push.recovery_s:.3f} s"
    assert any(recovered in line for line in lines)
    assert recovered in inspect_text
    assert f"max tilt {push.max_tilt_deg:.2f} deg" in "\n".join(lines)
    assert f"max tilt {push.max_tilt_deg:.2f} deg" in inspect_text
    assert f"settled {headless.settling_time_s:.3f} s after arming" in "\n".join(lines)
    assert f"settling time {headless.settling_time_s:.3f} s" in inspect_text
    steady = f"{headless.max_tilt_after_settling_deg:.2f} deg"
    assert f"steady tilt: within {steady} from 3 s after arming until the first push" in (
        "\n".join(lines)
    )
    assert f"steady tilt   {steady}" in inspect_text
    # Each number says what it is.
    assert "(|tilt| < 1 deg for good)" in "\n".join(lines)
    assert "(largest |tilt|)" in "\n".join(lines)
    # On the one tilt both read: the simulator's truth, which the recording holds.
    assert inspected.tilt_source == headless.tilt_source == "sim_truth"
    assert "the simulator's true tilt" in "\n".join(lines)
    assert "tilt          the simulator's true tilt (/sim/truth)" in inspect_text
    assert "(robot clock)" in "\n".join(lines)


def test_a_run_without_record_summarises_a_scratch_recording() -> None:
    summary = run_headless(duration_s=4.0, pushes=[Push(3.0, 0.5)], seed=2, fast=True)
    assert summary.recording is None
    assert summary.settling_time_s is not None
    (push,) = summary.pushes
    assert push.ended == "end"
    assert push.recovery_s is not None


def test_a_fall_after_a_push_is_said_as_such_beside_the_steady_tilt() -> None:
    # A push the law cannot catch: the robot falls (FAULT TILT) during the push's window.
    summary = run_headless(duration_s=8.0, pushes=[Push(6.0, 5.0)], seed=2, fast=True)
    assert summary.final_mode == "fault"
    (push,) = summary.pushes
    assert (push.recovery_s, push.ended) == (None, "fault")
    assert push.max_tilt_deg > 30.0
    text = "\n".join(summary.lines())
    assert "not recovered (fault), max tilt" in text
    # The steady tilt is the stretch before the push, and says so.
    assert summary.max_tilt_after_settling_deg is not None
    assert summary.max_tilt_after_settling_deg < 1.0
    assert "from 3 s after arming until the first push" in text
