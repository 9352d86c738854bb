"""Fixtures: a protocol-speaking robot on a pty, a station session on it, an event recorder."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterator
from pathlib import Path

import pytest

from groundstation.link.pty_robot import PtyRobot
from groundstation.session import Session, SessionOptions
from protocol.codec import Received
from tests.keeper import KeepingListener


class Recorder(KeepingListener):
    """A SessionListener that keeps everything it is given, with station arrival times."""

    def __init__(self) -> None:
        super().__init__()
        self.frame_times_ns: list[int] = []

    def on_received(self, t_ns: int, received: Received) -> None:
        with self.lock:
            self.frames.append((t_ns, received))
            self.frame_times_ns.append(time.monotonic_ns())


def wait_until(predicate: Callable[[], bool], timeout_s: float = 3.0) -> float:
    """Poll ``predicate``; returns the seconds it took, fails after ``timeout_s``."""
    start = time.monotonic()
    while time.monotonic() - start < timeout_s:
        if predicate():
            return time.monotonic() - start
        time.sleep(0.002)
    raise AssertionError(f"condition not met within {timeout_s} s")


@pytest.fixture
def port_path(tmp_path: Path) -> Path:
    return tmp_path / "ttyROBOT"


@pytest.fixture
def robot(port_path: Path) -> Iterator[PtyRobot]:
    peer = PtyRobot(port_path, telemetry_hz=500.0)
    peer.start()
    try:
        yield peer
    finally:
        peer.stop()


@pytest.fixture
def recorder() -> Recorder:
    return Recorder()


def make_session(robot: PtyRobot, recorder: Recorder, **options: object) -> Session:
    session = Session(str(robot.port_path), options=SessionOptions(**options))  # type: ignore[arg-type]
    session.add_listener(recorder)
    session.start()
    return session


@pytest.fixture
def session(robot: PtyRobot, recorder: Recorder) -> Iterator[Session]:
    s = make_session(robot, recorder, param_ack_timeout_s=0.2, command_timeout_s=0.3)
    try:
        # The first PARAM_GET answer tells the station what is applied.
        wait_until(lambda: s.params_state().applied is not None)
        yield s
    finally:
        s.close()
