"""The live station serves a robot file: its simulator, designed gains, shape and checks."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest

from groundstation.design.lqr import design_lqr, validate_gains
from groundstation.design.robot_design import design_for_robot, robot_model
from groundstation.errors import DesignError
from groundstation.link.pty_robot import PtyRobot
from groundstation.record import open_recording
from groundstation.robot import load_robot
from groundstation.robot.firmware_params import params_for_robot

from .conftest import wait_for

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"


@pytest.mark.sim
def test_the_simulated_robot_is_the_files_with_its_designed_gains(
    station_factory: Callable[..., Any], tmp_path: Path
) -> None:
    robot = load_robot(TEST_ROBOTS / "heavy_tall.toml")
    design = design_for_robot(robot)
    st = station_factory(robot=robot, record_dir=tmp_path / "rec")
    assert st.sim is not None
    assert st.sim.robot.config.mass_body_kg == robot.body.mass_kg
    assert st.sim.robot.config.motor_model == "dc"

    def applied() -> Any:
        return st.session.params_state().applied

    params = wait_for(
        lambda: (a := applied()) is not None and a.k_x != 0.0 and a,
        timeout_s=60.0,
        what="the robot file's set applied",
    )
    # Its file holds position: the 4-state design, all four gains.
    assert design.model.n_states == 4
    gains = (params.k_x, params.k_xdot, params.k_phi, params.k_phidot)
    assert gains == pytest.approx(design.K, rel=1e-5)
    # The Tune tab previews on the same model the gains came from.
    preview = st.controller.preview_lqr(robot.control.q11, robot.control.q22, robot.control.r)
    assert (preview.k1, preview.k2) == pytest.approx(design_for_robot(robot, states=2).K, rel=1e-6)
    # The station checks gains on the robot's own model: a stiff wheeled position-hold
    # design that the paper's cart would call unstable is sent and applied.
    weights = (30000.0, 3000.0, robot.control.q11, robot.control.q22)
    stiff = design_lqr(weights, 3.0, model=robot_model(robot, 4, "wheeled"))
    with pytest.raises(DesignError):
        validate_gains(stiff.K)  # on the paper's cart
    result = st.session.set_params(
        params_for_robot(robot, stiff, base=st.session.params_state().applied), timeout_s=10.0
    )
    assert result.ok, result.reason
    # The 3D view draws this robot.
    assert st.app.scene._geometry.body_height_m == robot.body.height_m
    st.recording.stop()
    (recorded,) = (tmp_path / "rec").glob("*.mcap")
    with open_recording(recorded) as rec:
        assert rec.robot["name"] == "heavy_tall"
        assert rec.sim["motor_model"] == "dc"


def test_a_real_robot_that_differs_from_its_file_is_told_not_changed(
    station_factory: Callable[..., Any], tmp_path: Path
) -> None:
    robot = load_robot(TEST_ROBOTS / "lipo_2s.toml")
    peer = PtyRobot(tmp_path / "ttyROBOT").start()
    try:
        st = station_factory(serial=str(tmp_path / "ttyROBOT"), robot=robot)

        def checks() -> list[str]:
            return [e.text for _, e in st.session.snapshot().events if e.code == "robot_file"]

        (line,) = wait_for(checks, timeout_s=30.0, what="the robot-file check")
        assert line.startswith("the robot's parameters differ from robot file lipo_2s: ")
        assert f"batt_v: robot 11.1 V, file {robot.battery.voltage_v:g} V" in line
        # Nothing was sent: the robot still runs its own set.
        applied = st.session.params_state().applied
        assert applied is not None
        assert applied.batt_v == pytest.approx(11.1, rel=1e-6)
    finally:
        peer.stop()
