"""Identification runs of the simulated robot, recorded once per test session."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from groundstation.identify import run_identification
from groundstation.robot import Robot, load_robot

TEST_ROBOTS = Path(__file__).resolve().parents[1] / "robots"
IDENT_ROBOT_FILE = TEST_ROBOTS / "ident_heavy.toml"
RUN_S = 20.0
"""The issue's longest identification run."""


@pytest.fixture(scope="session")
def ident_robot() -> Robot:
    return load_robot(IDENT_ROBOT_FILE)


@pytest.fixture(scope="session")
def ident_recording(
    tmp_path_factory: pytest.TempPathFactory, ident_robot: Robot
) -> Callable[[int], Path]:
    """``ident_recording(seed)``: a 20 s identification run of ident_heavy.toml (cached)."""
    made: dict[int, Path] = {}

    def make(seed: int) -> Path:
        if seed not in made:
            path = tmp_path_factory.mktemp(f"ident{seed}") / "ident.mcap"
            run_identification(ident_robot, RUN_S, path, seed=seed)
            made[seed] = path
        return made[seed]

    return make
