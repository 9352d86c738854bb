"""The Setup tab's runner on the real firmware in simavr: ARMED refusals and the page's hand.

Without ``sim_robot`` the runner treats the robot as a real one and asks the
page's hand; here the test is the user: when the page asks for the tilt, it
turns the held simulated robot by the scenario socket and presses Done.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Iterator
from contextlib import contextmanager

import pytest

from groundstation.session import Session
from groundstation.sim import SimConfig, SimulatedRobot
from groundstation.ui.setup_hand import PageHand
from groundstation.ui.setup_runner import PAGE_CLOSED, STEPS, SetupRunner
from protocol.spec import Mode
from tests.ui.conftest import wait_for

pytestmark = [pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(300)]

ARMED_LINE = "the robot is ARMED: disarm it before bring-up (the motors must be off)"


@contextmanager
def bench(imu_mount: str) -> Iterator[tuple[SimulatedRobot, Session]]:
    config = SimConfig(motor_model="dc", hold=True, tilt_deg=0.0, imu_mount=imu_mount)
    with SimulatedRobot(config=config, seed=4) as robot:
        session = Session(robot.port)
        session.start()
        try:
            yield robot, session
        finally:
            session.close()


def test_every_step_refuses_to_start_while_armed() -> None:
    with bench("standard") as (robot, session):
        wait_for(lambda: (t := session.latest()) is not None and t.mode == Mode.READY, 30, "READY")
        assert session.arm().outcome == "ok"
        # the acknowledgement comes before the first frame that says ARMED
        wait_for(lambda: (t := session.latest()) is not None and t.mode == Mode.ARMED, 5, "ARMED")
        runner = SetupRunner(session, sim_robot=lambda: robot)
        for step in STEPS:
            assert runner.start((step,), 1, None) is None
            assert runner.wait_idle(30.0)
        state = runner.state()
        assert state.stopped == dict.fromkeys(STEPS, ARMED_LINE)
        assert state.results == {}
        assert session.latest().mode == Mode.ARMED  # type: ignore[union-attr]


def test_on_a_real_robot_the_page_asks_and_the_step_waits_for_done() -> None:
    with bench("x_backward") as (robot, session):
        runner = SetupRunner(session)  # no simulated robot: the page's hand moves it
        asked: list[str] = []

        def user(text: str | None) -> None:
            if text is None:
                return
            asked.append(text)
            if text.startswith("Tilt"):
                robot.hold(-15.0, over_s=1.0)
            else:
                robot.hold(0.0)
            threading.Timer(0.2, hand.done).start()  # as a user presses Done after moving it

        hand = PageHand(user, timeout_s=30.0)
        assert runner.start(("imu",), 7, hand) is None
        assert runner.wait_idle(60.0)
        state = runner.state()
        assert state.stopped == {}, state.stopped
        assert state.results["imu"].verdict == "fixed", state.results["imu"].line
        assert state.wiring == {"imu_mount": "x_backward"}
        assert [a.split(" ", 1)[0] for a in asked] == ["Hold", "Tilt", "Hold"]


def test_cancel_stops_a_step_that_waits_for_done_at_once() -> None:
    with bench("standard") as (_robot, session):
        runner = SetupRunner(session)
        waiting = threading.Event()

        def page(text: str | None) -> None:
            if text is not None:
                waiting.set()

        hand = PageHand(page, timeout_s=60.0)
        assert runner.start(("imu", "gyro"), 7, hand) is None
        assert waiting.wait(10.0)
        runner.cancel(8)  # another page's cancel does nothing
        time.sleep(0.3)
        assert runner.state().running == "imu"
        start = time.monotonic()
        runner.cancel(7)
        assert runner.wait_idle(10.0)
        assert time.monotonic() - start < 2.0
        state = runner.state()
        assert state.stopped == {"imu": "cancelled on the page"}
        assert "gyro" not in state.results and "gyro" not in state.stopped
        # and the station runs the next step
        assert runner.start(("loop",), 8, PageHand(lambda _: None)) is None
        assert runner.wait_idle(30.0)
        assert runner.state().results["loop"].verdict == "pass"


def test_a_cancel_stops_the_simulated_hands_step_and_stands_the_robot_upright() -> None:
    with bench("x_backward") as (robot, session):
        runner = SetupRunner(session, sim_robot=lambda: robot)
        assert runner.start(("imu", "gyro"), 7, None) is None
        wait_for(lambda: runner.state().running == "imu", 10, "the IMU step running")
        # mid-turn: the scenario hand is tilting the robot forward
        wait_for(lambda: accel_tilt_deg(session) > 5.0, 30, "the robot tilted")
        runner.cancel(7, PAGE_CLOSED)
        assert runner.wait_idle(10.0)
        state = runner.state()
        assert state.stopped == {"imu": PAGE_CLOSED}
        assert state.results == {}
        wait_for(lambda: abs(accel_tilt_deg(session)) < 2.0, 10, "the robot upright again")


def accel_tilt_deg(session: Session) -> float:
    """The tilt the chip's accelerometer reads as mounted (x_backward: forward is positive)."""
    latest = session.latest()
    assert latest is not None
    return math.degrees(math.atan2(latest.ax, latest.az))


def test_closing_the_station_stops_the_step_of_any_page() -> None:
    with bench("standard") as (_robot, session):
        runner = SetupRunner(session)
        waiting = threading.Event()

        def page(text: str | None) -> None:
            if text is not None:
                waiting.set()

        assert runner.start(("imu",), 3, PageHand(page, timeout_s=60.0)) is None
        assert waiting.wait(10.0)
        runner.close()
        assert runner.state().running is None
        assert runner.state().stopped == {"imu": "the station closed"}
