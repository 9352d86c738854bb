"""A simulator killed under a running station comes back, and its controls work again.

The live station on the real firmware ELF in simavr; the robot-sim process is
killed with SIGKILL (what a crash or the OOM killer does). The supervisor
restarts it behind the same port path, the session reconnects to a robot that
rebooted, the page says what happened, and Push, Set tilt, Reset and Arm reach
the new simulator.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

from groundstation.ui.app import sim_notice_text
from groundstation.ui.sim_supervisor import SimNotice, SimSupervisor
from protocol.spec import Command, Mode
from tests.ui.conftest import wait_for

pytestmark = [pytest.mark.sim, pytest.mark.timeout(240)]


def _ready(station) -> None:
    session = station.session
    wait_for(lambda: session.snapshot().mode == Mode.READY, 90, "READY after calibration")


def test_a_killed_simulator_is_restarted_and_push_works_again(station) -> None:
    sim = station.sim
    session = station.session
    controller = station.controller
    assert isinstance(sim, SimSupervisor)
    _ready(station)
    controller.command(Command.ARM)
    wait_for(lambda: session.snapshot().mode == Mode.ARMED, 15, "ARMED")
    assert controller.sim_push(0.5) == "simulation: push 0.5 done"
    old = sim.robot
    assert old is not None
    old_pid = old.pid
    old_pty = os.path.realpath(sim.port)
    reboots = session.snapshot().reboots

    t_kill = time.monotonic()
    os.kill(old_pid, signal.SIGKILL)
    wait_for(lambda: not session.snapshot().connected, 10, "the link down")
    # While it is down, the controls say so in one line instead of failing later.
    down = wait_for(lambda: sim.robot is None and controller.sim_push(1.0), 10, "a push refused")
    assert down.startswith("simulation push failed: the simulated robot is restarting")
    assert not Path(sim.port).exists() or os.path.realpath(sim.port) != old_pty

    wait_for(lambda: sim.restarts == 1, 60, "the restart")
    wait_for(lambda: session.snapshot().connected, 30, "the link back")
    back_s = time.monotonic() - t_kill
    new = sim.robot
    assert new is not None and new.running and new.pid != old_pid
    assert session.snapshot().reboots == reboots + 1  # the robot booted afresh
    events = [text for _, _, text in station.model.status().events]
    assert any("simulated robot stopped" in t and "restarting in" in t for t in events)
    assert any("simulated robot restarted" in t for t in events)
    wait_for(lambda: "restarted" in station.app.sim_md.content, 10, "the page's notice")
    assert station.app.sim_md.visible

    # The truth stream follows the new simulator (the 3D ghost and the true-tilt plot).
    t_sim = wait_for(lambda: (tr := session.snapshot().truth) and tr.t_sim_s, 10, "truth")
    wait_for(lambda: session.snapshot().truth.t_sim_s != t_sim, 10, "fresh truth")

    _ready(station)
    assert controller.sim_tilt(3.0) == "simulation: set tilt 3 done"
    assert controller.sim_reset() == "simulation: reset done"
    controller.command(Command.ARM)
    wait_for(lambda: session.snapshot().mode == Mode.ARMED, 15, "ARMED on the new simulator")
    time.sleep(1.0)  # let it settle after the release
    assert controller.sim_push(1.0) == "simulation: push 1 done"

    def gyro_peak_dps() -> float:
        rate = station.model.window(1.0).col("gyro_rate_dps")
        return float(np.nanmax(np.abs(rate))) if rate.size else 0.0

    # The push reached the plant: the gyro saw about 1 rad/s (57 deg/s) at once.
    wait_for(lambda: gyro_peak_dps() > 30.0, 5, "the push in the gyro")
    wait_for(lambda: abs(session.snapshot().telemetry.kf_angle_deg) < 3.0, 15, "recovered")
    assert session.snapshot().mode == Mode.ARMED
    controller.command(Command.DISARM)
    wait_for(lambda: session.snapshot().mode != Mode.ARMED, 5, "DISARMED")
    print(f"link back {back_s:.1f} s after the SIGKILL")  # noqa: T201  (the figure for the report)


def test_the_page_line_of_the_supervisor() -> None:
    t = 1_800_000_000.0
    assert sim_notice_text(None, t) == ""
    down = SimNotice("warning", "simulated robot stopped (process 7 ended); restarting in 0.5 s", t)
    assert sim_notice_text(down, t + 3600).startswith("**Simulator DOWN:** simulated robot stopped")
    up = SimNotice("info", "simulated robot restarted after 1.2 s (restart 1)", t)
    assert sim_notice_text(up, t + 10).startswith("**Simulator:** simulated robot restarted")
    assert sim_notice_text(up, t + 61) == ""  # a restart is news for a minute


def test_a_failed_restart_is_one_line_and_the_next_try_waits_longer(tmp_path: Path) -> None:
    from groundstation.sim import SimulatedRobot

    starts: list[str] = []
    notices: list[SimNotice] = []

    def start() -> SimulatedRobot:
        starts.append("start")
        if len(starts) == 2:  # the first restart finds no firmware
            return SimulatedRobot(elf=tmp_path / "missing.elf", build=False, fast=True)
        return SimulatedRobot(seed=2, fast=True)

    with SimSupervisor(start, notify=notices.append, backoff_s=(0.1, 0.3)) as sim:
        first = sim.robot
        assert first is not None and os.path.realpath(sim.port) == first.pty_path
        os.kill(first.pid, signal.SIGKILL)
        wait_for(lambda: sim.restarts == 1, 30, "the second restart attempt")
        robot = sim.robot
        assert robot is not None and robot.running
        assert os.path.realpath(sim.port) == robot.pty_path
        sim.set_tilt(2.0)  # the controls reach the new simulator (a SimError otherwise)
    assert len(starts) == 3
    texts = [n.text for n in notices]
    assert [n.level for n in notices] == ["warning", "error", "info"]
    assert texts[0].startswith("simulated robot stopped (process ")
    assert texts[0].endswith("restarting in 0.1 s")
    assert texts[1].startswith("simulated robot did not restart: ")
    assert texts[1].endswith("; next try in 0.3 s")
    assert "\n" not in texts[1]
    assert texts[2].startswith("simulated robot restarted after ")
    assert not Path(sim.port).exists()  # closed: nothing left behind
