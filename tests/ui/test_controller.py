import math

import numpy as np
import pytest

from groundstation.ui import rules
from groundstation.ui.controller import Controller
from groundstation.ui.design_adapter import StationDesigner
from groundstation.ui.rules import Refused
from protocol.messages import Params
from protocol.spec import Command, Mode, ParamStatus
from tests.ui.fakes import FakeRobot


class Clock:
    def __init__(self) -> None:
        self.t = 0.0

    def __call__(self) -> float:
        return self.t


def make(sim: bool = True, ack: bool = True):
    robot = FakeRobot()
    robot.ack_params = ack
    clock = Clock()
    c = Controller(robot, StationDesigner(), sim=robot if sim else None, clock=clock)
    robot.listeners.append(c)
    robot.step(1)  # the controller learns the mode from telemetry
    return robot, c, clock


def test_apply_sends_the_designed_gains_and_shows_what_the_robot_echoed():
    robot, c, _ = make()
    c.apply_lqr(1650.0, 25.0, 1.0)
    sent = robot.sent_params[-1]
    # Paper Table 2, first row: K = (46.5885, 6.2051).
    assert sent.k_phi == pytest.approx(46.5885, abs=1e-3)
    assert sent.k_phidot == pytest.approx(6.2051, abs=1e-3)
    assert (sent.q_phi, sent.q_phidot, sent.r) == (1650.0, 25.0, 1.0)
    st = c.param_state()
    assert st.outcome == "applied"
    assert st.applied == sent
    assert "46.588" in st.text


@pytest.mark.parametrize(
    ("q11", "q22", "r", "reason"),
    [
        (float("nan"), 25.0, 3.0, "not finite"),
        (99999.0, 25.0, 3.0, "outside"),
        (-1.0, 25.0, 3.0, "outside"),
        (1650.0, 25.0, 0.0, "outside"),
        ("1650", 25.0, 3.0, "not a number"),
        (True, 25.0, 3.0, "not a number"),
    ],
)
def test_bad_weights_never_leave_the_station(q11, q22, r, reason):
    robot, c, _ = make()
    text = c.apply_lqr(q11, q22, r)
    assert reason in text
    assert robot.sent_params == []
    assert c.param_state().outcome == "rejected"


def test_unstable_expert_gains_are_refused_with_the_design_reason():
    robot, c, _ = make()
    text = c.apply_k(1.0, 1.0)
    assert "not asymptotically stable" in text
    assert robot.sent_params == []
    c.apply_k(29.7, 4.1)
    assert robot.sent_params[-1].k_phi == pytest.approx(29.7, rel=1e-6)


def test_pending_until_the_robot_answers_and_one_set_at_a_time():
    robot, c, _ = make(ack=False)
    c.apply_kalman(0.002, 0.003, 1.5)
    assert c.param_state().outcome == "pending"
    # A second set is refused while the first waits for its ack.
    assert "still waiting" in c.apply_kalman(0.004, 0.003, 1.5)
    assert len(robot.sent_params) == 1
    robot.answer_params()
    st = c.param_state()
    assert st.outcome == "applied"
    assert st.applied.kf_q_angle == pytest.approx(0.002)
    assert "Q_angle = 0.002" in st.text


def test_a_robot_rejection_shows_the_robots_reason():
    robot, c, _ = make()
    robot.force_status = ParamStatus.REFUSED_MODE
    c.apply_kalman(0.002, 0.003, 1.5)
    st = c.param_state()
    assert st.outcome == "rejected"
    assert "REFUSED_MODE" in st.text
    assert "robot" in st.text
    assert st.applied == robot.params == Params.defaults()  # unchanged on the robot


def test_revert_goes_back_to_the_set_before_the_last_change():
    robot, c, _ = make()
    c.apply_lqr(1650.0, 25.0, 3.0)
    first = c.param_state().applied
    c.apply_lqr(1700.0, 30.0, 1.0)
    assert c.param_state().applied != first
    c.revert()
    assert c.param_state().applied == first
    assert robot.sent_params[-1] == first


def test_live_mode_is_rate_limited_and_waits_for_acks():
    robot, c, clock = make(ack=False)
    c.set_live(True)
    c.live_lqr(1650.0, 25.0, 2.0)
    assert c.previews.wait_idle(10.0)  # the candidate is designed on the preview thread
    c.tick()
    assert len(robot.sent_params) == 1
    # More slider moves while the first is unacked: nothing sent, newest kept.
    for q11 in (1700.0, 1750.0, 1800.0):
        c.live_lqr(q11, 25.0, 2.0)
        clock.t += 0.05
        c.tick()
    assert c.previews.wait_idle(10.0)
    c.tick()
    assert len(robot.sent_params) == 1
    # The ack arrives: the newest candidate goes out at the next allowed tick.
    robot.answer_params()
    clock.t += 0.2
    c.tick()
    assert len(robot.sent_params) == 2
    assert robot.sent_params[-1].q_phi == 1800.0


def test_command_rules_are_enforced_on_the_server():
    robot, c, _ = make()
    robot.mode = Mode.DISARMED
    robot.step(1)
    assert "ARM needs READY" in c.command(Command.ARM)
    assert robot.sent_commands == []
    robot.mode = Mode.FAULT
    robot.step(1)
    assert "refused in FAULT" in c.command(Command.CALIBRATE)
    assert "refused in FAULT" in c.command(Command.RESET_J)
    c.command(Command.DISARM)
    assert robot.sent_commands == [Command.DISARM]
    assert "DISARM: OK" in c.command_text
    c.command(Command.CALIBRATE)
    c.command(Command.ARM)
    assert robot.sent_commands[-1] == Command.ARM
    assert robot.mode == Mode.ARMED
    assert "ARM: OK" in c.command_text


def test_sim_actions_are_checked_and_only_exist_in_simulation():
    robot, c, _ = make()
    assert "outside" in c.sim_push(50.0)
    assert "not finite" in c.sim_push(math.inf)
    before = robot.phi_dot_dps
    c.sim_push(1.0)
    assert robot.phi_dot_dps == pytest.approx(before + math.degrees(1.0))
    _, real, _ = make(sim=False)
    assert "only in simulation" in real.sim_push(1.0)


def test_ranges_take_the_tighter_of_widget_and_protocol_bounds():
    assert rules.R.check(0.01) == 0.01
    with pytest.raises(Refused, match="outside"):
        rules.K2.check(100.5)
    with pytest.raises(Refused, match="not finite"):
        rules.Q22.check(float("-inf"))


# Every entry point that takes a page's value, with the value in each position.
ENTRY_POINTS = {
    "apply_lqr": (1650.0, 25.0, 3.0),
    "apply_lqr4": (0.1, 0.0, 1650.0, 25.0, 3.0),
    "apply_k": (29.7, 4.1),
    "apply_k4": (-0.18, -1.08, 29.7, 4.1),
    "apply_kalman": (0.001, 0.003, 0.03),
    "nudge": (5.0,),
    "sim_push": (1.0,),
    "sim_tilt": (5.0,),
    "preview_lqr": (1650.0, 25.0, 3.0),
    "preview_lqr4": (0.1, 0.0, 1650.0, 25.0, 3.0),
    "preview_k": (29.7, 4.1),
    "preview_k4": (-0.18, -1.08, 29.7, 4.1),
}
NOT_NUMBERS = ["7.25", True, False, np.True_, None, [1.0], b"1", 1 + 2j, object()]


def _calls():
    for name, good in ENTRY_POINTS.items():
        for i in range(len(good)):
            yield name, good, i


@pytest.mark.parametrize("bad", NOT_NUMBERS, ids=repr)
@pytest.mark.parametrize("call", list(_calls()), ids=lambda c: f"{c[0]}[{c[2]}]")
def test_a_value_that_is_not_a_number_never_becomes_a_parameter(call, bad, capsys, caplog):
    name, good, position = call
    robot, c, _ = make()
    sent = (len(robot.sent_params), len(robot.sent_commands), robot.phi_dot_dps, robot.phi_deg)
    args = list(good)
    args[position] = bad
    result = getattr(c, name)(*args, *((1,) if name == "nudge" else ()))
    text = result.reason if name.startswith("preview") else result
    assert "is not a number" in text
    assert "\n" not in text
    assert (
        len(robot.sent_params),
        len(robot.sent_commands),
        robot.phi_dot_dps,
        robot.phi_deg,
    ) == sent
    if not name.startswith("preview"):  # the line the page shows beside the control
        shown = (
            c.command_text if name in ("nudge", "sim_push", "sim_tilt") else c.param_state().text
        )
        assert shown == text
    assert capsys.readouterr().err == ""
    assert all(r.exc_info is None for r in caplog.records)


def test_the_one_coercion_takes_numbers_of_every_kind_and_nothing_else():
    assert rules.number("x", 3) == 3.0
    assert rules.number("x", np.float32(0.5)) == 0.5
    assert rules.number("x", np.int64(7)) == 7.0
    assert rules.Q11.check(np.float64(1650.0)) == 1650.0
    with pytest.raises(Refused, match=r"^x: inf is not finite$"):
        rules.number("x", 10**400)  # beyond float: refused, not an OverflowError
    with pytest.raises(
        Refused, match=r"^x: 'aaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaaa\.\.\. is not a number$"
    ):
        rules.number("x", "a" * 500)  # one short line, whatever the client sent
    with pytest.raises(Refused, match="direction True is not"):
        rules.direction("NUDGE", True)
    with pytest.raises(Refused, match="'on' is not on or off"):
        rules.switch("Live", "on")


def test_a_nudge_direction_of_true_or_a_live_switch_of_a_string_is_refused():
    robot, c, _ = make()
    assert c.nudge(5.0, True) == "station refused: NUDGE: direction True is not +1 or -1"
    assert c.set_live("yes") == "station refused: Live: 'yes' is not on or off"
    assert not c.live
    assert c.set_live(True) == "live on"
    assert c.command("ARM") == "station refused: 'ARM' is not a command"
    assert robot.sent_commands == []
