"""The default robot, on DC motors, balances the way the paper's robot does on its ideal force.

The real firmware ELF in simavr, the paper's robot file (25GA370 motors behind an
L298 on a 3S battery), the gains designed from the file's weights on the wheeled
model: the paper's 2-state law.
"""

from __future__ import annotations

import json
from itertools import pairwise
from pathlib import Path

import pytest
from mcap.reader import make_reader

from groundstation.sim.headless import Push, run_headless

pytestmark = [pytest.mark.sim, pytest.mark.slow]

LOOP_HZ = 500
SATURATION_RUN_LIMIT_S = 0.050


def _telemetry(path: Path) -> list[dict[str, float]]:
    with path.open("rb") as f:
        return [json.loads(m.data) for _, _, m in make_reader(f).iter_messages(["/telemetry"])]


def _longest_saturated_run(frames: list[dict[str, float]]) -> int:
    """Consecutive frames in which the drive clipped a duty (its counter went up)."""
    longest = run = 0
    for before, after in pairwise(frames):
        run = run + 1 if (after["drive_sat"] - before["drive_sat"]) % 65536 else 0
        longest = max(longest, run)
    return longest


def test_the_paper_law_on_dc_motors_holds_and_recovers_a_push(tmp_path: Path) -> None:
    record = tmp_path / "push.mcap"
    lines: list[str] = []
    summary = run_headless(
        duration_s=12.0,
        pushes=[Push(8.0, 1.0)],
        seed=3,
        fast=True,
        record=record,
        progress=lines.append,
        motor_model="dc",
    )
    assert summary.lost == 0
    assert (summary.final_mode, summary.final_fault) == ("armed", "none")
    # Released at 5 deg: |phi| < 1 deg from 3 s after arming until the push.
    assert summary.max_tilt_after_settling_deg is not None
    assert summary.max_tilt_after_settling_deg < 1.0, lines[-8:]
    (push,) = summary.pushes
    # Recovered (|phi| < 1 deg for good, to the end of the run) within 0.5 s.
    assert push.recovery_s is not None, lines[-8:]
    assert push.recovery_s <= 0.5

    frames = _telemetry(record)
    t0 = frames[0]["t_mcu_us"]
    after_push = [f for f in frames if (f["t_mcu_us"] - t0) * 1e-6 >= 0.0]
    assert len(after_push) > 10 * LOOP_HZ
    # The wheels' duty never saturates for more than 50 ms.
    assert _longest_saturated_run(after_push) <= SATURATION_RUN_LIMIT_S * LOOP_HZ
    # The drive reports the battery it drives from: a 3S pack, sagging a little under load.
    volts = [f["batt_mv"] / 1000 for f in after_push if f["mode"] == "armed"]
    assert 10.0 < min(volts) <= max(volts) < 11.2
