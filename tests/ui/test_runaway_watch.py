"""The runaway watch and the status line's numbers: applied force, loop time, wheel speed."""

from __future__ import annotations

import re

import msgspec
import pytest

from groundstation.ui.live_model import LiveModel
from groundstation.ui.runaway_watch import (
    AMBER_FRACTION,
    RED_FRACTION,
    RunawayWatch,
    level_of,
    wheel_speed_limit_mps,
)
from groundstation.ui.status import (
    RecordingState,
    applied_force_n,
    format_log,
    format_status,
    recording_failure_text,
)
from protocol.codec import Received
from protocol.messages import Params, Telemetry
from protocol.spec import Mode

PERIOD_US = 2000.0


def telemetry(mode: Mode, *, u: float = 0.0, loop_us: int = 600, fault: int = 0) -> Telemetry:
    return Telemetry(
        t_us=1000, ax=0, ay=0, az=16384, gx=0, gy=0, gz=0, acc_angle_deg=0.0,
        gyro_rate_dps=0.0, kf_angle_deg=0.0, kf_bias_dps=0.0, enc_left=0, enc_right=0,
        u=u, J=0.0, mode=int(mode), fault=fault, loop_us=loop_us, overruns=0, tx_dropped=0,
    )  # fmt: skip


def status_of(*frames: Telemetry):
    model = LiveModel(capacity=64)
    for i, tm in enumerate(frames):
        model.on_received(i, Received(i, tm))
    return model, model.status()


# -- u: the force applied, not the law's output ---------------------------------------


@pytest.mark.parametrize("mode", [Mode.READY, Mode.FAULT, Mode.DISARMED, Mode.CALIBRATING])
def test_the_motors_are_off_outside_armed_and_the_line_says_so(mode: Mode) -> None:
    # Reported: u = -41.8 N in FAULT and -2.6 N in READY, with the motors off.
    model, st = status_of(telemetry(mode, u=-41.8))
    assert applied_force_n(st.telemetry, None) == 0.0
    text = format_status(st, RecordingState(), now_s=model.now_s(), sim=False)
    assert "**u:** +0.00 N applied (motors off; the law computes -41.80 N)" in text


def test_armed_applies_the_law_clipped_at_u_max() -> None:
    u_max = Params.defaults().u_max
    model, st = status_of(telemetry(Mode.ARMED, u=-2.575))
    text = format_status(st, RecordingState(), now_s=model.now_s(), sim=False)
    assert "**u:** -2.58 N applied," in text  # the law's output is what the motors get
    model, st = status_of(telemetry(Mode.ARMED, u=-41.8))
    assert applied_force_n(st.telemetry, None) == -u_max
    text = format_status(st, RecordingState(), now_s=model.now_s(), sim=False)
    assert f"**u:** {-u_max:+.2f} N applied (the law's -41.80 N clipped at u_max)" in text


# -- the watch ------------------------------------------------------------------------


def test_levels_at_the_thresholds() -> None:
    assert level_of(AMBER_FRACTION - 1e-9) == "ok"
    assert level_of(AMBER_FRACTION) == "amber"
    assert level_of(RED_FRACTION - 1e-9) == "amber"
    assert level_of(RED_FRACTION) == "red"


def test_a_climbing_loop_time_turns_amber_then_red_and_says_it_once() -> None:
    watch = RunawayWatch()
    levels, lines = [], []
    # 45 % to 95 % of the period over 20 s, sampled at 30 Hz (the reported runaway: 45 -> 80 %).
    for i in range(600):
        t = i / 30.0
        loop_us = PERIOD_US * (0.45 + 0.5 * i / 600)
        reading = watch.observe(
            t, loop_us=loop_us, period_us=PERIOD_US, speed_mps=0.1, speed_limit_mps=2.5
        )
        assert reading.loop is not None
        levels.append(reading.loop.level)
        lines.extend(reading.lines)
    assert levels[0] == "ok" and levels[-1] == "red"
    first_amber, first_red = levels.index("amber"), levels.index("red")
    assert first_amber < first_red
    assert "ok" not in levels[first_amber:]
    # The median of the last second lags the climb by half a second at most.
    amber_at = 0.45 + 0.5 * first_amber / 600
    assert AMBER_FRACTION <= amber_at <= AMBER_FRACTION + 0.5 * 0.5 / 20 + 1e-9
    assert len(lines) == 1, lines
    assert "loop takes" in lines[0] and "FAULT OVERRUN" in lines[0]


def test_one_long_iteration_is_not_a_warning() -> None:
    watch = RunawayWatch()
    for i in range(60):
        loop_us = 1950.0 if i == 40 else 800.0  # a parameter set's iteration
        reading = watch.observe(
            i / 30.0, loop_us=loop_us, period_us=PERIOD_US, speed_mps=0.0, speed_limit_mps=2.5
        )
        assert reading.loop is not None and reading.loop.level == "ok"
        assert reading.lines == ()


def test_a_speed_that_falls_back_below_amber_is_said_again_next_time() -> None:
    watch = RunawayWatch()
    said = []
    for i, speed in enumerate([0.5] * 30 + [2.3] * 60 + [1.9] * 60 + [2.3] * 60 + [0.5] * 60):
        reading = watch.observe(
            i / 30.0, loop_us=800, period_us=PERIOD_US, speed_mps=-speed, speed_limit_mps=2.5
        )
        said.extend(reading.lines)
    # 2.3 m/s is 92 % of 2.5 (red); 1.9 m/s is 76 % (amber: not re-armed); 0.5 is ok.
    assert len(said) == 1, said
    assert "2.30 m/s, 92 % of the robot's runaway limit 2.50 m/s" in said[0]
    for i, speed in enumerate([2.3] * 60):
        said.extend(
            watch.observe(
                100 + i / 30.0,
                loop_us=800,
                period_us=PERIOD_US,
                speed_mps=speed,
                speed_limit_mps=2.5,
            ).lines
        )
    assert len(said) == 2


def test_the_limit_is_the_robots_own_else_the_specs_default() -> None:
    defaults = Params.defaults()
    assert wheel_speed_limit_mps(None) == defaults.wheel_speed_max_mps
    own = msgspec.structs.replace(defaults, wheel_speed_max_mps=1.25)
    assert wheel_speed_limit_mps(own) == 1.25


def test_the_status_line_colours_and_names_the_levels() -> None:
    watch = RunawayWatch()
    for i in range(30):
        reading = watch.observe(
            i / 30.0, loop_us=1760, period_us=PERIOD_US, speed_mps=1.9, speed_limit_mps=2.5
        )
    model, st = status_of(telemetry(Mode.ARMED, loop_us=1760))
    text = format_status(st, RecordingState(), now_s=model.now_s(), sim=False, watch=reading)
    loop = re.search(
        r'<span data-watch="loop" data-level="(\w+)" style="([^"]*)">([^<]*)</span>', text
    )
    speed = re.search(
        r'<span data-watch="speed" data-level="(\w+)" style="([^"]*)">([^<]*)</span>', text
    )
    assert loop is not None and speed is not None, text
    assert loop.group(1) == "red" and "color:" in loop.group(2)
    assert loop.group(3) == "1760 us of 2000 us (88 %, 1 s median) near its limit"
    assert speed.group(1) == "amber" and "color:" in speed.group(2)
    assert speed.group(3) == "1.90 m/s, 76 % of the runaway limit 2.50 m/s high"


def test_outside_text_is_escaped_in_the_shared_status_and_log() -> None:
    # Viser's markdown renders raw HTML: a typed directory must not become markup.
    rec = RecordingState(
        failure="No space left on device; salvage with: groundstation salvage "
        "<img src=x onerror=alert(1)>.part"
    )
    assert "<img" not in recording_failure_text(rec)
    assert "&lt;img src=x onerror=alert(1)&gt;" in recording_failure_text(rec)
    model = LiveModel(capacity=8)
    model.note("info", "recording started: <b>x</b>.mcap")
    assert "&lt;b&gt;x&lt;/b&gt;.mcap" in format_log(model.status())
