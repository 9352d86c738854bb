"""NUDGE's argument rule and the position-hold test, as the firmware applies them."""

from __future__ import annotations

import math
import struct

import msgspec
import pytest

from protocol import codec
from protocol.messages import CommandMsg, Params, check_nudge, position_hold
from protocol.spec import NUDGE_MAX_M, Command, CommandStatus


def f32_next_up(x: float) -> float:
    bits = struct.unpack("<I", struct.pack("<f", x))[0]
    return float(struct.unpack("<f", struct.pack("<I", bits + 1))[0])


@pytest.mark.parametrize(
    ("arg_m", "status"),
    [
        (0.0, CommandStatus.OK),
        (0.05, CommandStatus.OK),
        (-0.05, CommandStatus.OK),
        (NUDGE_MAX_M, CommandStatus.OK),  # inclusive, after f32 rounding of both
        (-NUDGE_MAX_M, CommandStatus.OK),
        (f32_next_up(NUDGE_MAX_M), CommandStatus.INVALID_ARG),
        (-f32_next_up(NUDGE_MAX_M), CommandStatus.INVALID_ARG),
        (0.5, CommandStatus.INVALID_ARG),
        (1.0, CommandStatus.INVALID_ARG),
        (math.nan, CommandStatus.INVALID_ARG),
        (math.inf, CommandStatus.INVALID_ARG),
        (-math.inf, CommandStatus.INVALID_ARG),
        (1e300, CommandStatus.INVALID_ARG),  # beyond f32: never packed
    ],
)
def test_check_nudge(arg_m: float, status: CommandStatus) -> None:
    assert check_nudge(arg_m) == status


def test_a_nudge_round_trips_the_wire() -> None:
    message = CommandMsg(9, Command.NUDGE, -0.0625)
    frame = codec.encode(message, 3)
    assert codec.decode(frame).message == message
    # 0.05 m is not an f32: the robot sees the nearest f32, which still passes.
    received = codec.decode(codec.encode(CommandMsg(10, Command.NUDGE, 0.05), 4)).message
    assert isinstance(received, CommandMsg)
    assert received.arg == pytest.approx(0.05, abs=1e-9) and received.arg != 0.05
    assert check_nudge(received.arg) == CommandStatus.OK


@pytest.mark.parametrize("name", ["k_x", "k_xdot", "q_x", "q_xdot"])
def test_position_hold_is_any_x_gain_or_weight(name: str) -> None:
    paper = Params.defaults()
    assert not position_hold(paper)
    assert position_hold(msgspec.structs.replace(paper, **{name: -0.1}))
