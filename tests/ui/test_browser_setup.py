"""The Setup tab in a real headless Chromium, on the real firmware ELF in simavr.

Each test serves only the Setup tab on a viser server of its own, built on a
real Session connected to the simulated robot: the DC robot held upright, its
IMU chip mounted facing backward (the firmware is not told), moved by the
simulator's scenario hand. The robot file Write changes is a temporary copy of
``tests/robots/miswired.toml``.
"""

from __future__ import annotations

import contextlib
import shutil
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pytest
import viser

from groundstation.robot import load_robot
from groundstation.session import Session
from groundstation.sim import SimConfig, SimulatedRobot
from groundstation.ui.setup_runner import PAGE_CLOSED, SetupRunner
from groundstation.ui.setup_tab import SetupTab
from tests.ui.conftest import CONTROLS_TIMEOUT_MS, VIEWPORT, screenshot, wait_for

pytestmark = [pytest.mark.browser, pytest.mark.sim, pytest.mark.slow, pytest.mark.timeout(420)]

MISWIRED = Path(__file__).parents[1] / "robots" / "miswired.toml"


@dataclass
class SetupStation:
    """A viser server with only the Setup tab, the simulated robot and its session."""

    server: viser.ViserServer
    robot: SimulatedRobot
    session: Session
    runner: SetupRunner
    robot_path: Path
    tabs: dict[int, SetupTab] = field(default_factory=dict)
    contexts: list[Any] = field(default_factory=list)

    @property
    def url(self) -> str:
        return f"http://127.0.0.1:{self.server.get_port()}"

    def open_page(self, browser: Any) -> Any:
        context = browser.new_context(viewport=VIEWPORT)
        self.contexts.append(context)
        page = context.new_page()
        page.set_default_timeout(CONTROLS_TIMEOUT_MS)
        page.goto(self.url)
        page.get_by_role("button", name="Run all", exact=True).wait_for()
        return page

    def newest_tab(self, known: int = 0) -> SetupTab:
        wait_for(lambda: len(self.tabs) > known, 30, "the page's Setup tab")
        return self.tabs[max(self.tabs)]


@contextlib.contextmanager
def serve(tmp_path: Path, *, scenario_hand: bool) -> Iterator[SetupStation]:
    """The station; without ``scenario_hand`` the runner sees a real robot and asks the page."""
    robot_path = tmp_path / "miswired.toml"
    shutil.copyfile(MISWIRED, robot_path)
    config = SimConfig(motor_model="dc", hold=True, tilt_deg=0.0, imu_mount="x_backward")
    with SimulatedRobot(config=config, seed=4) as robot:
        session = Session(robot.port)
        session.start()
        server = viser.ViserServer(host="127.0.0.1", port=0, verbose=False)
        server.gui.configure_theme(show_share_button=False)
        runner = SetupRunner(
            session, sim_robot=(lambda: robot) if scenario_hand else None, robot_path=robot_path
        )
        station = SetupStation(server, robot, session, runner, robot_path)

        def connect(client: viser.ClientHandle) -> None:
            tabs = client.gui.add_tab_group()
            station.tabs[client.client_id] = SetupTab(tabs, client, runner)

        def disconnect(client: viser.ClientHandle) -> None:
            tab = station.tabs.pop(client.client_id, None)
            if tab is not None:
                tab.close()

        server.on_client_connect(connect)
        server.on_client_disconnect(disconnect)
        try:
            yield station
        finally:
            for context in station.contexts:
                with contextlib.suppress(Exception):  # closed by the test, or the browser gone
                    context.close()
            runner.wait_idle(30.0)
            server.stop()
            session.close()


@pytest.fixture
def setup_station(tmp_path: Path) -> Iterator[SetupStation]:
    with serve(tmp_path, scenario_hand=True) as station:
        yield station


@pytest.fixture
def asking_station(tmp_path: Path) -> Iterator[SetupStation]:
    with serve(tmp_path, scenario_hand=False) as station:
        yield station


def click(page: Any, name: str) -> None:
    page.get_by_role("button", name=name, exact=True).click()


def wait_text(page: Any, text: str, timeout_ms: int = 60_000) -> None:
    page.get_by_text(text).first.wait_for(timeout=timeout_ms)


def test_the_imu_step_finds_the_chip_backward_and_write_fixes_the_robot_file(
    browser: Any, setup_station: SetupStation
) -> None:
    station = setup_station
    page = station.open_page(browser)
    tab = station.newest_tab()
    click(page, "Run IMU mounting")
    wait_for(lambda: "imu" in station.runner.state().results, 60, "the IMU step's verdict")
    wait_text(page, "FIXED")
    wait_text(page, 'set [wiring] imu_mount = "x_backward"')
    result = station.runner.state().results["imu"]
    assert result.verdict == "fixed"
    assert result.values["imu_mount"] == "x_backward"
    assert result.values["tilt_deg"] == pytest.approx(15.0, abs=1.0)
    # the live tilt under the mounting found: the held robot is upright again
    assert "as found (x_backward)" in tab.tilt.content
    click(page, "Run Gyro calibration")
    wait_for(lambda: "gyro" in station.runner.state().results, 60, "the gyro step's verdict")
    gyro = station.runner.state().results["gyro"]
    assert gyro.verdict == "pass", gyro.line
    wait_text(page, "PASS")
    wait_text(page, "gyro calibrated: bias")
    assert load_robot(station.robot_path).wiring.imu_mount == "standard"
    click(page, "Write to robot file")
    wait_text(page, "wrote [wiring] imu_mount = 'x_backward' to")
    wait_text(page, str(station.robot_path))
    written = load_robot(station.robot_path)
    assert written.wiring.imu_mount == "x_backward"
    assert not written.wiring.confirmed  # the motors and encoders were not checked
    text = station.robot_path.read_text(encoding="utf-8")
    assert "# 180 deg about its Z axis). The simulator wires it so" in text  # comments kept
    screenshot(page, "setup-imu-fixed.png")


def test_a_second_page_sees_the_step_running_and_cannot_start_another(
    browser: Any, asking_station: SetupStation
) -> None:
    station = asking_station  # its steps wait for Done: running for as long as the test needs
    first = station.open_page(browser)
    first_tab = station.newest_tab()
    second = station.open_page(browser)
    second_tab = station.newest_tab(known=1)
    assert second_tab is not first_tab
    click(first, "Run IMU mounting")
    wait_text(first, "Hold the robot upright and still, then press Done.")
    wait_text(second, "IMU mounting is running on another page")
    run_loop = second.get_by_role("button", name="Run Loop timing", exact=True)
    wait_for(run_loop.is_disabled, 30, "the second page's Run buttons disabled")
    assert second.get_by_role("button", name="Run all", exact=True).is_disabled()
    # the instruction and its buttons are the first page's only
    assert not second.get_by_role("button", name="Done", exact=True).is_visible()
    assert not second.get_by_role("button", name="Cancel", exact=True).is_visible()
    # disabled is only what the page shows: the runner refuses the second page itself
    refusal = station.runner.start(("loop",), second_tab.client_id, None)
    assert refusal == "a step is running on another page"
    station.runner.cancel(second_tab.client_id)  # nor can it stop the first page's step
    assert station.runner.state().running == "imu"
    screenshot(second, "setup-running-elsewhere.png")
    click(first, "Cancel")
    wait_for(lambda: not run_loop.is_disabled(), 30, "the second page's buttons back")
    click(second, "Run Loop timing")
    wait_for(lambda: "loop" in station.runner.state().results, 60, "the loop step's verdict")
    loop = station.runner.state().results["loop"]
    assert loop.verdict == "pass", loop.line
    wait_text(second, "overruns; link")


def test_closing_the_page_mid_step_stops_it_and_the_next_step_runs(
    browser: Any, asking_station: SetupStation
) -> None:
    station = asking_station
    closing = station.open_page(browser)
    station.newest_tab()
    other = station.open_page(browser)
    station.newest_tab(known=1)
    click(closing, "Run all")
    wait_text(closing, "Hold the robot upright and still, then press Done.")
    wait_text(other, "IMU mounting is running on another page")
    station.contexts[0].close()
    wait_for(lambda: station.runner.state().running is None, 30, "the worker to end its step")
    state = station.runner.state()
    assert state.stopped == {"imu": PAGE_CLOSED}
    assert "gyro" not in state.results  # Run all went no further
    wait_text(other, f"NOT RUN: {PAGE_CLOSED}")
    click(other, "Run Loop timing")
    wait_for(lambda: "loop" in station.runner.state().results, 60, "the loop step's verdict")
    assert station.runner.state().results["loop"].verdict == "pass"


def test_on_a_real_robot_the_page_says_what_to_do_and_done_and_cancel_answer(
    browser: Any, asking_station: SetupStation
) -> None:
    station = asking_station
    page = station.open_page(browser)
    done = page.get_by_role("button", name="Done", exact=True)
    click(page, "Run IMU mounting")
    # the user's part, as the page asks for it: the scenario socket's hand is theirs
    for ask, tilt_deg, over_s in (
        ("Hold the robot upright and still, then press Done.", 0.0, None),
        ("Tilt the robot about 15 deg forward", -15.0, 1.0),
        ("Hold the robot upright and still, then press Done.", 0.0, None),
    ):
        wait_text(page, ask)
        station.robot.hold(tilt_deg, over_s=over_s)
        done.click()
    wait_for(lambda: station.runner.state().running is None, 60, "the IMU step's end")
    state = station.runner.state()
    assert state.stopped == {}, state.stopped
    assert state.results["imu"].values["imu_mount"] == "x_backward"
    wait_text(page, "FIXED")
    click(page, "Run Gyro calibration")
    wait_text(page, "Hold the robot upright and still, then press Done.")
    screenshot(page, "setup-asks.png")
    click(page, "Cancel")
    wait_for(lambda: station.runner.state().running is None, 10, "the cancelled step's end")
    assert station.runner.state().stopped == {"gyro": "cancelled on the page"}
    wait_text(page, "NOT RUN: cancelled on the page")
    wait_for(lambda: not done.is_visible(), 10, "Done hidden")
