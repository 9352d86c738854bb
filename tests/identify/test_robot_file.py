"""The identified plant written back as a robot file: l and I solved, the rest kept."""

from __future__ import annotations

import json
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

from groundstation.design.model import wheeled_model
from groundstation.identify import IdentifyError, body_from_plant, write_identified_robot
from groundstation.robot import DEFAULT_ROBOT_FILE, Robot, load_robot
from tests.identify.conftest import IDENT_ROBOT_FILE


@pytest.mark.parametrize(
    "robot_file", [DEFAULT_ROBOT_FILE, IDENT_ROBOT_FILE], ids=["paper", "ident"]
)
def test_the_files_own_a21_and_b2_give_back_its_body(robot_file: Path) -> None:
    robot = load_robot(robot_file)
    model = wheeled_model(robot, 2)
    body = body_from_plant(robot, float(model.A[1, 0]), float(model.B[1, 0]))
    assert body.com_height_m == pytest.approx(robot.body.com_height_m, rel=1e-9)
    assert body.inertia_kg_m2 == pytest.approx(robot.body.inertia_kg_m2, rel=1e-9)


def _design_model(path: Path) -> tuple[float, float]:
    """a21 and b2 of the model ``groundstation design --robot PATH`` designs for."""
    done = subprocess.run(
        [sys.executable, "-m", "groundstation", "design", "--robot", str(path), "--states", "2",
         "--json"],
        capture_output=True, text=True, timeout=120, check=True,
    )  # fmt: skip
    model = json.loads(done.stdout)["model"]
    return float(model["A"][1][0]), float(model["B"][1][0])


def test_design_of_the_written_file_has_the_identified_a21_and_b2(
    ident_robot: Robot, tmp_path: Path
) -> None:
    # A plant 10 % and 7 % off the file's, as an identification finds (measured: README).
    a21 = 0.9 * float(wheeled_model(ident_robot, 2).A[1, 0])
    b2 = 0.93 * float(wheeled_model(ident_robot, 2).B[1, 0])
    out = tmp_path / "identified.toml"
    written = write_identified_robot(ident_robot, a21, b2, 0.00175, out)
    designed_a21, designed_b2 = _design_model(out)
    assert designed_a21 == pytest.approx(a21, rel=0.01)
    assert designed_b2 == pytest.approx(b2, rel=0.01)
    # What can be weighed and measured is the file's; l, I and the friction are solved.
    before, after = tomllib.loads(ident_robot.toml_text), tomllib.loads(out.read_text())
    assert after["name"] == "ident_heavy_identified" == written.name
    assert after["body"]["mass_kg"] == before["body"]["mass_kg"]
    assert after["base"] == before["base"]
    assert after["motor"]["coulomb_friction_n_m"] == 0.00175
    assert after["body"]["com_height_m"] != before["body"]["com_height_m"]
    for table in ("driver", "battery", "encoder", "imu", "control"):
        assert after[table] == before[table]
    assert "# solved for the identified a21" in out.read_text()


def test_a_centre_of_mass_above_the_top_raises_the_body(ident_robot: Robot, tmp_path: Path) -> None:
    # A weaker input and a faster fall: a taller robot than the file's 0.17 m.
    out = tmp_path / "tall.toml"
    written = write_identified_robot(ident_robot, 30.0, 2.0, None, out)
    assert written.body.com_height_m > ident_robot.body.height_m
    assert written.body.height_m == pytest.approx(written.body.com_height_m, rel=1e-5)
    model = wheeled_model(written, 2)
    assert float(model.A[1, 0]) == pytest.approx(30.0, rel=1e-4)
    assert float(model.B[1, 0]) == pytest.approx(2.0, rel=1e-4)


@pytest.mark.parametrize(
    ("a21", "b2", "why"),
    [(60.0, 2.0, "centre of mass at or below the axle"), (30.0, 1.6, "negative body inertia")],
)
def test_a_plant_no_body_gives_is_refused_in_one_line(
    ident_robot: Robot, tmp_path: Path, a21: float, b2: float, why: str
) -> None:
    out = tmp_path / "impossible.toml"
    with pytest.raises(IdentifyError, match=why) as caught:
        write_identified_robot(ident_robot, a21, b2, None, out)
    assert "\n" not in str(caught.value)
    assert not out.exists()
