"""The motor test's and the roll's readings, on telemetry made by each way of wiring a wheel."""

from __future__ import annotations

import itertools
import math

import pytest

from groundstation.bringup.wheels import (
    WheelSample,
    analyse_motor_run,
    analyse_roll,
    wheel_fix,
)
from groundstation.errors import BringupError

CPR = 1496
BREAKAWAY = 0.0724  # the simulated 25GA370's, lifted
NO_LOAD_RAD_S = 223.0 / 60.0 * 2.0 * math.pi  # at full duty


def _run(
    side: str, *, count_sign: int, turns: str | None = None, top: float = 0.3
) -> list[WheelSample]:
    """A 2 s ramp to ``top`` then 0.5 s at it, 500 Hz; the wheel ``turns`` counts."""
    turns = side if turns is None else turns
    out: list[WheelSample] = []
    count = 0.0
    for k in range(1250):
        t = k / 500.0
        duty = min(top, top * t / 2.0)
        speed = max(0.0, (duty - BREAKAWAY) / (1.0 - BREAKAWAY)) * NO_LOAD_RAD_S
        count += count_sign * speed / (2 * math.pi) * CPR / 500.0
        d = round(duty * 255)
        c = int(count)
        out.append(
            WheelSample(
                t,
                d if side == "left" else 0,
                d if side == "right" else 0,
                c if turns == "left" else 0,
                c if turns == "right" else 0,
            )
        )
    return out


def test_a_motor_test_gives_the_wheels_breakaway_duty_and_speed() -> None:
    run = analyse_motor_run("left", _run("left", count_sign=+1), enc_cpr=CPR)
    assert (run.turned, run.forward) == ("left", True)
    assert run.breakaway_duty == pytest.approx(BREAKAWAY, abs=0.01)
    assert run.top_duty == pytest.approx(0.3, abs=0.005)
    expected = (0.3 - BREAKAWAY) / (1 - BREAKAWAY) * NO_LOAD_RAD_S
    assert run.speed_rad_s == pytest.approx(expected, rel=0.03)


@pytest.mark.parametrize(
    ("motor_reversed", "encoder_reversed", "motor_flag", "encoder_flag"),
    list(itertools.product([False, True], repeat=4)),
)
def test_each_wiring_of_a_wheel_is_told_apart_from_the_flags_in_force(
    motor_reversed: bool, encoder_reversed: bool, motor_flag: bool, encoder_flag: bool
) -> None:
    # what the firmware reports: its flags undo (or add) the robot's reversals
    motor_seen = motor_reversed != motor_flag
    encoder_seen = encoder_reversed != encoder_flag
    count_sign = -1 if motor_seen != encoder_seen else +1
    run = analyse_motor_run("right", _run("right", count_sign=count_sign), enc_cpr=CPR)
    rolled = -800 if encoder_seen else 800
    roll = analyse_roll(WheelSample(0, 0, 0, 0, 0), WheelSample(1, 0, 0, 750, rolled))
    by_roll = wheel_fix(run, roll=roll, motor_flag=motor_flag, encoder_flag=encoder_flag)
    # the same wheel driven on the floor: the robot goes backward when the motor is reversed
    by_motion = wheel_fix(
        run, moved_forward=not motor_seen, motor_flag=motor_flag, encoder_flag=encoder_flag
    )
    for fix in (by_roll, by_motion):
        assert (fix.motor_reversed, fix.encoder_reversed) == (motor_reversed, encoder_reversed)
        assert (fix.motor_was_wrong, fix.encoder_was_wrong) == (motor_seen, encoder_seen)
        if not motor_seen and not encoder_seen:
            assert fix.line() == "the right motor and encoder are wired right"


def test_swapped_sides_and_a_dead_motor_are_said() -> None:
    roll = analyse_roll(WheelSample(0, 0, 0, 0, 0), WheelSample(1, 0, 0, 700, 700))
    swapped = analyse_motor_run("left", _run("left", count_sign=1, turns="right"), enc_cpr=CPR)
    with pytest.raises(BringupError, match="left motor turns the right wheel's encoder"):
        wheel_fix(swapped, roll=roll, motor_flag=False, encoder_flag=False)
    dead = analyse_motor_run("left", _run("left", count_sign=0), enc_cpr=CPR)
    assert dead.turned is None
    with pytest.raises(BringupError, match=r"left wheel did not turn at duty 0\.30"):
        wheel_fix(dead, roll=roll, motor_flag=False, encoder_flag=False)


def test_a_motor_the_firmware_never_drove_and_a_short_roll_are_refused() -> None:
    idle = [WheelSample(k / 500, 0, 0, 0, 0) for k in range(100)]
    with pytest.raises(BringupError, match="did not drive the left motor"):
        analyse_motor_run("left", idle, enc_cpr=CPR)
    with pytest.raises(BringupError, match="right encoder counted 12 while the robot rolled"):
        analyse_roll(WheelSample(0, 0, 0, 0, 0), WheelSample(1, 0, 0, 500, 12))


def test_the_roll_gives_counts_per_revolution_when_its_distance_is_known() -> None:
    roll = analyse_roll(
        WheelSample(0, 0, 0, 100, -50),
        WheelSample(1, 0, 0, 100 + 2992, -50 - 2992),
        revolutions=2.0,
    )
    assert roll.counts_per_rev("left") == pytest.approx(1496)
    assert roll.counts_per_rev("right") == pytest.approx(1496)
    assert (
        analyse_roll(WheelSample(0, 0, 0, 0, 0), WheelSample(1, 0, 0, 500, 500)).counts_per_rev(
            "left"
        )
        is None
    )


def test_one_direction_reference_exactly() -> None:
    run = analyse_motor_run("left", _run("left", count_sign=1), enc_cpr=CPR)
    with pytest.raises(ValueError, match="exactly one of roll and moved_forward"):
        wheel_fix(run, motor_flag=False, encoder_flag=False)
