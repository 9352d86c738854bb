"""Parameter files: TOML round trips, one-line refusals, and save/diff/load on the real firmware."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from groundstation.params_command import run_params_command
from groundstation.params_file import (
    ParamsFileError,
    differences,
    params_from_toml,
    params_to_toml,
)
from groundstation.robot import load_robot
from groundstation.robot.firmware_params import params_for_robot
from groundstation.sim.headless import design_for_sim
from protocol.messages import Params, params_hash
from protocol.spec import PARAM_FIELDS


def robot_file_set() -> Params:
    robot = load_robot()
    return params_for_robot(robot, design_for_sim(robot, "dc"))


@pytest.mark.parametrize("params", [Params.defaults(), robot_file_set()], ids=["defaults", "robot"])
def test_a_saved_set_reads_back_equal_with_its_hash(params: Params) -> None:
    text = params_to_toml(params, source="test")
    assert f"hash 0x{params_hash(params):08x}" in text
    for field in PARAM_FIELDS:  # every field, with its unit and bounds
        assert re.search(rf"^{field.name} = \S+  # {re.escape(field.unit)}: ", text, re.M)
    back = params_from_toml(text, base=Params.defaults())
    assert back == params
    assert params_hash(back) == params_hash(params)


def test_a_partial_file_changes_only_its_fields() -> None:
    base = robot_file_set()
    wanted = params_from_toml("[params]\nk_phi = 35.0\nloop_hz = 250\n", base=base)
    assert wanted.k_phi == 35.0 and wanted.loop_hz == 250
    rows = differences({"base": base, "file": wanted})
    assert [r.name for r in rows] == ["k_phi", "loop_hz"]


@pytest.mark.parametrize(
    ("text", "words"),
    [
        ("[params]\nk_phi = 9999\n", "k_phi = 9999 is outside 0 .. 500"),
        ("[params]\nk_phee = 1.0\n", "k_phee is not a robot parameter"),
        ("[params]\nk_phi = true\n", "k_phi = True is not a number"),
        ('[params]\nk_phi = "30"\n', "k_phi = '30' is not a number"),
        ("[params]\nk_phi = nan\n", "k_phi = nan is not finite"),
        ("[params]\nloop_hz = 250.5\n", "loop_hz = 250.5 must be a whole number"),
        ("[gains]\nk_phi = 30.0\n", "has no [params] table"),
        ("k_phi = = 3\n", "is not TOML"),
    ],
)
def test_a_wrong_file_is_one_line(text: str, words: str) -> None:
    with pytest.raises(ParamsFileError) as info:
        params_from_toml(text, base=Params.defaults(), where="f.toml")
    message = str(info.value)
    assert words in message
    assert "\n" not in message
    assert message.startswith("f.toml")


@pytest.mark.sim
@pytest.mark.timeout(240)
def test_save_diff_and_load_on_the_simulated_robot(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "robot.toml"
    run_params_command("save", path, serial=None)
    saved = capsys.readouterr().out
    ram = robot_file_set()  # the simulated robot runs its robot file's set
    assert f"(hash 0x{params_hash(ram):08x}) to {path}" in saved
    assert params_from_toml(path.read_text(), base=Params.defaults()) == ram

    text = path.read_text()
    text = re.sub(r"^k_phi = \S+", "k_phi = 35.0", text, flags=re.M)
    text = re.sub(r"^kf_r = \S+", "kf_r = 2.0", text, flags=re.M)
    path.write_text(text)
    run_params_command("diff", path, serial=None)
    diff = capsys.readouterr().out.splitlines()
    assert diff[0].endswith("fields differ")
    rows = {line.split()[0]: line.split()[2:] for line in diff[2:] if not line.startswith("EEP")}
    assert rows["k_phi"] == ["35", f"{ram.k_phi:g}", "?", f"{Params.defaults().k_phi:g}"]
    assert rows["kf_r"] == ["2", "1", "?", "1"]
    assert "EEPROM: no valid set (the robot booted from its defaults)" in diff

    run_params_command("load", path, serial=None, eeprom=True)
    loaded = capsys.readouterr().out
    wanted = params_from_toml(text, base=ram)
    assert f"applied {path} to RAM (hash 0x{params_hash(wanted):08x})" in loaded
    assert "saved to EEPROM" in loaded
    assert re.search(r"^k_phi\s+N/rad\s+31\.\d+\s+35$", loaded, re.M)


@pytest.mark.sim
def test_a_wrong_file_fails_before_the_robot_starts(tmp_path: Path) -> None:
    path = tmp_path / "bad.toml"
    path.write_text("[params]\ntilt_cutoff_deg = 90\n")
    out_of_bounds = re.escape("tilt_cutoff_deg = 90 is outside 10 .. 80")
    with pytest.raises(ParamsFileError, match=out_of_bounds):
        run_params_command("load", path, serial=None)
    with pytest.raises(ParamsFileError, match="cannot read"):
        run_params_command("diff", tmp_path / "missing.toml", serial=None)
