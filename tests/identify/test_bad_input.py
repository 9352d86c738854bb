"""Recordings no fit can be trusted on: one line saying why, never a number."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from groundstation.errors import GroundstationError
from groundstation.identify import IdentifyError, run_identification
from groundstation.identify.command import run_identify_command
from groundstation.record import Recorder
from groundstation.robot import DEFAULT_ROBOT_FILE, Robot
from groundstation.sim.headless import Push, recording_metadata, run_headless

pytestmark = [pytest.mark.sim, pytest.mark.slow]


def _refusal(path: Path, capsys: pytest.CaptureFixture[str], **options: object) -> str:
    with pytest.raises(GroundstationError) as caught:
        run_identify_command(path, **options)  # type: ignore[arg-type]
    assert capsys.readouterr().out == ""  # no number printed
    message = str(caught.value)
    assert "\n" not in message
    return message


def test_a_recording_without_telemetry(
    ident_robot: Robot, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "empty.mcap"
    Recorder(path, metadata=recording_metadata(ident_robot, "dc")).close()
    assert "has no /telemetry" in _refusal(path, capsys)


def test_a_file_that_is_not_a_recording(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "notes.mcap"
    path.write_text("not a recording\n")
    _refusal(path, capsys)


def test_a_recording_of_another_robot_file(
    ident_recording: Callable[[int], Path], capsys: pytest.CaptureFixture[str]
) -> None:
    message = _refusal(ident_recording(2), capsys, robot_path=DEFAULT_ROBOT_FILE)
    assert "is a recording of robot file 'ident_heavy', not of" in message
    assert "cannot be trusted" in message


def test_a_recording_too_short(
    ident_robot: Robot, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "short.mcap"
    run_identification(ident_robot, 3.0, path, seed=4)
    message = _refusal(path, capsys)
    assert "too short to identify the plant" in message


def test_a_fault_while_armed(
    ident_robot: Robot, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "fault.mcap"
    summary = run_headless(
        duration_s=8.0, pushes=[Push(4.0, 12.0)], seed=3, fast=True, record=path,
        robot_file=ident_robot,
    )  # fmt: skip
    assert summary.final_fault == "tilt"
    message = _refusal(path, capsys)
    assert "FAULT TILT at t=" in message
    assert "cannot be trusted" in message


def test_a_recording_without_excitation(
    ident_robot: Robot, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    # Its file holds position stiffly: standing still, the wheels hardly turn.
    path = tmp_path / "quiet.mcap"
    run_headless(duration_s=12.0, seed=3, fast=True, record=path, robot_file=ident_robot)
    message = _refusal(path, capsys)
    assert "identification run" in message


def test_the_ideal_force_source(
    ident_robot: Robot, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "cart.mcap"
    run_headless(
        duration_s=6.0, seed=3, fast=True, record=path, robot_file=ident_robot,
        motor_model="ideal_force",
    )  # fmt: skip
    assert "wheeled robot on DC motors" in _refusal(path, capsys)


def test_the_run_refuses_a_duration_out_of_bounds(ident_robot: Robot, tmp_path: Path) -> None:
    with pytest.raises(GroundstationError, match="--duration must be in"):
        run_identification(ident_robot, 0.0, tmp_path / "none.mcap")
    with pytest.raises(GroundstationError, match="--duration must be in"):
        run_identification(ident_robot, 61.0, tmp_path / "none.mcap")
    assert not (tmp_path / "none.mcap").exists()
    assert issubclass(IdentifyError, ValueError)
