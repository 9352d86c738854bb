"""Link and session against the simulated robot: the real firmware ELF in simavr on a pty."""

from __future__ import annotations

import math
import os
import time
from collections.abc import Iterator
from pathlib import Path

import msgspec
import pytest

from groundstation.errors import DesignError
from groundstation.session import Session, SessionOptions
from protocol.messages import ParamAck, Params, Telemetry, params_hash
from protocol.spec import SPEC_HASH, Command

from .conftest import Recorder, wait_until

pytestmark = pytest.mark.sim

SimulatedRobot = pytest.importorskip("groundstation.sim").SimulatedRobot


def start_sim() -> object:
    return SimulatedRobot(seed=7)


@pytest.fixture
def sim() -> Iterator[object]:
    robot = start_sim()
    try:
        yield robot
    finally:
        robot.close()  # type: ignore[attr-defined]


def open_session(port: str, recorder: Recorder, **options: object) -> Session:
    session = Session(port, options=SessionOptions(**options))  # type: ignore[arg-type]
    session.add_listener(recorder)
    session.start()
    wait_until(lambda: session.params_state().applied is not None, 3.0)
    return session


def acks(recorder: Recorder) -> list[ParamAck]:
    with recorder.lock:
        return [r.message for _, r in recorder.frames if isinstance(r.message, ParamAck)]


def test_handshake_stats_and_param_round_trip_with_the_firmware(sim: object) -> None:
    recorder = Recorder()
    session = open_session(sim.port, recorder)  # type: ignore[attr-defined]
    try:
        hello = session.snapshot().hello
        assert hello is not None
        assert hello.spec_hash == SPEC_HASH
        time.sleep(1.2)
        stats = session.link_stats()
        assert stats.connected
        assert stats.frames_per_s > 200  # 500 Hz at real time; a loaded host runs it slower
        assert stats.lost == 0
        assert stats.crc_errors == 0
        assert stats.framing_errors == 0
        assert stats.clock_fit_points >= 3
        with recorder.lock:
            assert sum(isinstance(r.message, Telemetry) for _, r in recorder.frames) > 200

        wanted = msgspec.structs.replace(Params.defaults(), k_phi=35.5, k_phidot=4.5)
        result = session.set_params(wanted)
        assert result.ok, result.reason
        assert result.applied == wanted
        assert result.round_trip_s is not None
        # The firmware's own hash (next heartbeat) is the station's hash of the set.
        wait_until(lambda: session.params_state().robot_hash == params_hash(wanted), 2.5)
        assert session.params_state().verified

        ping = session.ping()
        assert ping.ok
        assert ping.round_trip_s is not None
    finally:
        session.close()


@pytest.mark.parametrize(
    "changes",
    [
        {"k_phi": math.nan},
        {"k_phidot": math.inf},
        {"k_phi": 900.0},
        {"k_phi": 1.0, "k_phidot": 0.1},
    ],
)
def test_bad_gains_never_reach_the_firmware(sim: object, changes: dict[str, float]) -> None:
    recorder = Recorder()
    session = open_session(sim.port, recorder)  # type: ignore[attr-defined]
    try:
        before = len(acks(recorder))
        with pytest.raises(DesignError):
            session.set_params(msgspec.structs.replace(Params.defaults(), **changes))
        time.sleep(1.2)  # a heartbeat later
        assert len(acks(recorder)) == before  # the firmware answered nothing: it got nothing
        assert session.params_state().robot_hash == params_hash(Params.defaults())
    finally:
        session.close()


def test_reboot_command_is_detected_and_asks_before_reapplying(sim: object) -> None:
    recorder = Recorder()
    session = open_session(sim.port, recorder)  # type: ignore[attr-defined]
    try:
        time.sleep(1.1)  # uptime to go back from
        session.disarm()  # out of a possible FAULT: REBOOT is refused there
        wanted = msgspec.structs.replace(Params.defaults(), k_phi=33.0)
        assert session.set_params(wanted).ok
        result = session.command(Command.REBOOT)
        assert result.ok, result.reason
        recorder.wait_for("reboot", 5.0)
        recorder.wait_for("reapply_needed", 2.0)
        state = session.params_state()
        assert state.reapply_needed
        assert state.desired == wanted
        assert session.reapply_params().ok
        wait_until(lambda: session.params_state().robot_hash == params_hash(wanted), 2.5)
    finally:
        session.close()


def test_restarting_the_simulator_reconnects_within_a_second(tmp_path: Path) -> None:
    port = tmp_path / "ttyROBOT"
    first = start_sim()
    os.symlink(first.port, port)  # type: ignore[attr-defined]
    recorder = Recorder()
    session = open_session(str(port), recorder, auto_reapply=True)
    second = None
    try:
        wanted = msgspec.structs.replace(Params.defaults(), k_phi=34.0)
        assert session.set_params(wanted).ok
        time.sleep(1.1)
        first.close()  # type: ignore[attr-defined]
        recorder.wait_for("disconnected", 2.0)
        second = start_sim()
        mark = len(recorder.events)
        tmp = tmp_path / "ttyROBOT.new"
        os.symlink(second.port, tmp)  # type: ignore[attr-defined]
        os.replace(tmp, port)
        back = time.monotonic()
        recorder.wait_for("reconnected", 2.0, after=mark)
        assert time.monotonic() - back < 1.0
        recorder.wait_for("reboot", 2.0, after=mark)  # a new simulator is a new boot
        recorder.wait_for("params_reapply", 2.0, after=mark)
        wait_until(lambda: session.params_state().applied == wanted, 2.0)
        assert session.link_stats().reconnects == 1
    finally:
        session.close()
        first.close()  # type: ignore[attr-defined]
        if second is not None:
            second.close()  # type: ignore[attr-defined]
