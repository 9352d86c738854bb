"""What a wheel's motor test and a roll by hand say about its motor, encoder and wiring.

The motor test spins one wheel alone (the robot lifted, the wheels free) at a
slowly rising duty and watches both encoders. It tells which encoder that
motor turns (the other one: the motors or the encoders are swapped), whether
the count rises with a forward duty, the duty at which the wheel breaks free
(the drive's deadband) and the speed at the top duty. A forward count with a
forward duty means "motor and encoder agree"; which of the two is reversed
needs a direction that does not come from the motor: the roll by hand, where
the user rolls the robot forward (or turns the wheel forward) and the
encoder's count must rise.

Inputs are the raw TELEMETRY values (counts as the robot reports them, duty in
1/255) with robot time; the wiring flags the firmware applied while they were
taken are passed in, so the verdicts are about the robot, not about the flags.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Final, Literal

from groundstation.errors import BringupError

__all__ = [
    "MIN_ROLL_COUNTS",
    "MotorRun",
    "RollFinding",
    "Side",
    "WheelFix",
    "WheelSample",
    "analyse_motor_run",
    "analyse_roll",
    "wheel_fix",
]

Side = Literal["left", "right"]

MOVING_COUNTS_PER_S: Final = 50.0
"""A wheel turning less than this (about 1/30 rev/s at 1496 cpr) is standing still."""

MIN_ROLL_COUNTS: Final = 100
"""A roll by hand must turn the wheel at least this far for its direction to count."""


@dataclass(frozen=True, slots=True)
class WheelSample:
    """One telemetry frame's wheel data: robot time (s), duties (1/255) and counts."""

    t_s: float
    duty_left: int
    duty_right: int
    enc_left: int
    enc_right: int


@dataclass(frozen=True, slots=True)
class MotorRun:
    """What one motor's test found.

    Parameters
    ----------
    side : Side
        The motor that was driven.
    turned : Side or None
        The encoder that counted (``None``: neither did).
    forward : bool
        Whether its count rose with the forward duty (as the firmware's wiring flags
        stood during the test).
    breakaway_duty : float
        The duty (0..1) at which the wheel started to turn.
    top_duty : float
        The largest duty of the test (0..1).
    speed_rad_s : float
        The wheel's speed over the last part of the test, at the top duty.

    """

    side: Side
    turned: Side | None
    forward: bool
    breakaway_duty: float
    top_duty: float
    speed_rad_s: float


@dataclass(frozen=True, slots=True)
class RollFinding:
    """A roll forward by hand: each encoder's count and the counts per wheel revolution."""

    counts_left: int
    counts_right: int
    revolutions: float | None

    def counts_per_rev(self, side: Side) -> float | None:
        """Counts per revolution from the roll, when the distance was known."""
        if self.revolutions is None or self.revolutions == 0.0:
            return None
        counts = self.counts_left if side == "left" else self.counts_right
        return abs(counts) / self.revolutions


def analyse_motor_run(side: Side, samples: Sequence[WheelSample], *, enc_cpr: int) -> MotorRun:
    """Read one motor test: which encoder turned, which way, from which duty, how fast.

    Parameters
    ----------
    side : Side
        The motor driven with a rising forward duty (the other at 0).
    samples : sequence of WheelSample
        The telemetry of the test, oldest first.
    enc_cpr : int
        Encoder counts per wheel revolution (for the speed).

    Returns
    -------
    MotorRun
        What was found.

    Raises
    ------
    BringupError
        Too few samples, or the duty never rose (the firmware did not drive it).

    """
    if len(samples) < 10:
        raise BringupError("the motor test has too few telemetry frames to judge")
    duties = [(s.duty_left if side == "left" else s.duty_right) / 255.0 for s in samples]
    top = max(duties, key=abs)
    if abs(top) < 0.02:
        raise BringupError(
            f"the firmware did not drive the {side} motor (duty stayed at {top:.2f}): is the "
            "robot DISARMED and READY?"
        )
    dl = samples[-1].enc_left - samples[0].enc_left
    dr = samples[-1].enc_right - samples[0].enc_right
    own, other = (dl, dr) if side == "left" else (dr, dl)
    span_s = samples[-1].t_s - samples[0].t_s
    turned: Side | None
    if max(abs(dl), abs(dr)) < MOVING_COUNTS_PER_S * span_s * 0.2:
        turned = None
    elif abs(own) >= abs(other):
        turned = side
    else:
        turned = "right" if side == "left" else "left"
    counts = [s.enc_left if turned == "left" else s.enc_right for s in samples]
    rising = (own if turned == side else other) * (1 if top > 0 else -1) > 0
    breakaway = abs(top)
    for k in range(1, len(samples)):
        # the rate over the last ten frames (20 ms at 500 Hz): a count's quantisation is noise
        j = max(0, k - 10)
        dt = samples[k].t_s - samples[j].t_s
        if turned is not None and dt > 0 and abs(counts[k] - counts[j]) / dt > MOVING_COUNTS_PER_S:
            breakaway = abs(duties[j])
            break
    tail = [s for s, d in zip(samples, duties, strict=True) if abs(d) >= 0.95 * abs(top)]
    speed = 0.0
    if turned is not None and len(tail) >= 2 and tail[-1].t_s > tail[0].t_s:
        c0 = tail[0].enc_left if turned == "left" else tail[0].enc_right
        c1 = tail[-1].enc_left if turned == "left" else tail[-1].enc_right
        speed = abs(c1 - c0) / (tail[-1].t_s - tail[0].t_s) / enc_cpr * 2.0 * math.pi
    return MotorRun(side, turned, rising, breakaway, abs(top), speed)


def analyse_roll(
    before: WheelSample, after: WheelSample, *, revolutions: float | None = None
) -> RollFinding:
    """Read a roll forward by hand between two still moments.

    Raises
    ------
    BringupError
        A wheel turned less than ``MIN_ROLL_COUNTS`` (not rolled, or its encoder dead).

    """
    left = after.enc_left - before.enc_left
    right = after.enc_right - before.enc_right
    for side, counts in (("left", left), ("right", right)):
        if abs(counts) < MIN_ROLL_COUNTS:
            raise BringupError(
                f"the {side} encoder counted {counts} while the robot rolled: roll it further "
                f"(at least a quarter turn of the wheels), or check that encoder's wiring"
            )
    return RollFinding(left, right, revolutions)


@dataclass(frozen=True, slots=True)
class WheelFix:
    """One wheel's wiring as the tests found it: the flags the firmware should have."""

    side: Side
    motor_reversed: bool
    encoder_reversed: bool
    motor_was_wrong: bool
    encoder_was_wrong: bool

    def line(self) -> str:
        """One line: what is wired wrong on this wheel, or that it is right."""
        wrong = [
            what
            for what, bad in (
                (f"the {self.side} motor's leads are reversed", self.motor_was_wrong),
                (f"the {self.side} encoder counts backward", self.encoder_was_wrong),
            )
            if bad
        ]
        return "; ".join(wrong) if wrong else f"the {self.side} motor and encoder are wired right"


def wheel_fix(
    run: MotorRun,
    *,
    roll: RollFinding | None = None,
    moved_forward: bool | None = None,
    motor_flag: bool,
    encoder_flag: bool,
) -> WheelFix:
    """The wheel's reversal flags from its motor test and one direction it does not give.

    The robot reports counts and duties after its current flags (``motor_flag``,
    ``encoder_flag``); the motor test says whether the count rose with a forward duty,
    i.e. whether motor and encoder are reversed alike. The other fact is either a
    ``roll`` forward by hand (a falling count: the encoder is reversed) or whether the
    robot ``moved_forward`` when that motor drove it forward on the floor (as the
    accelerometer felt it: if not, the motor is reversed).

    Raises
    ------
    BringupError
        The motor turned the other wheel's encoder (swapped connectors) or no encoder.
    ValueError
        Not exactly one of ``roll`` and ``moved_forward``.

    """
    if (roll is None) == (moved_forward is None):
        raise ValueError("wheel_fix needs exactly one of roll and moved_forward")
    if run.turned is None:
        raise BringupError(
            f"the {run.side} wheel did not turn at duty {run.top_duty:.2f}: check that motor's "
            "power and leads (and that the wheels are off the ground)"
        )
    if run.turned != run.side:
        raise BringupError(
            f"the {run.side} motor turns the {run.turned} wheel's encoder: the motors' (or the "
            "encoders') connectors are swapped between the sides"
        )
    # the count rises with a forward duty exactly when motor and encoder are reversed alike
    if roll is not None:
        encoder_wrong = (roll.counts_left if run.side == "left" else roll.counts_right) < 0
        motor_wrong = encoder_wrong == run.forward
    else:
        motor_wrong = not moved_forward
        encoder_wrong = motor_wrong == run.forward
    return WheelFix(
        run.side,
        motor_flag != motor_wrong,
        encoder_flag != encoder_wrong,
        motor_wrong,
        encoder_wrong,
    )
