"""The Examples sections of the design modules run and print what they claim."""

from __future__ import annotations

import doctest
import importlib

import pytest


@pytest.mark.parametrize(
    "module",
    [
        "groundstation.design.model",
        "groundstation.design.lqr",
        "groundstation.design.kalman_preview",
        "groundstation.design.robot_design",
    ],
)
def test_examples(module: str) -> None:
    result = doctest.testmod(importlib.import_module(module), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0
    assert result.failed == 0
