"""One line per fact in the station's event log: the real firmware in simavr, its fault.

The robot reports a transition three ways (its MODE_CHANGE and FAULT events and
every telemetry frame); the session says it once, a fault with its name, and
the recording's ``/log`` and the review's jump list read that one line.
"""

from __future__ import annotations

import logging
import re
import time
from pathlib import Path

import pytest

from groundstation.record import Recorder, open_recording
from groundstation.review.events import timeline_events
from groundstation.session import Session
from groundstation.sim import SimConfig, SimulatedRobot
from protocol.spec import Mode

pytestmark = [pytest.mark.sim, pytest.mark.timeout(180)]


def wait(predicate, timeout_s: float, what: str):  # type: ignore[no-untyped-def]
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if value := predicate():
            return value
        time.sleep(0.05)
    pytest.fail(f"timed out waiting for {what}")


def test_a_fault_is_one_line_that_names_it(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.DEBUG, logger="groundstation.session")
    path = tmp_path / "fault.mcap"
    with SimulatedRobot(config=SimConfig(seed=3, speed=0.0)) as robot:
        session = Session(robot.port)
        recorder = Recorder(path)
        session.add_listener(recorder)
        try:
            session.start()
            wait(lambda: session.snapshot().mode == Mode.READY, 60, "READY")
            params = session.params_state().applied
            assert params is not None
            assert session.set_params(params, timeout_s=5.0).ok
            assert session.arm().ok
            robot.set_tilt(60.0)  # beyond the 45 deg cutoff: FAULT TILT
            wait(lambda: session.snapshot().mode == Mode.FAULT, 20, "FAULT")
            time.sleep(0.5)  # the frames after the fault: they must not say it again
        finally:
            session.close()
            recorder.close()
    events = [e for _, e in session.snapshot().events if e.source == "robot"]
    faults = [e for e in events if e.code == "fault" or re.search(r"\bfault\b", e.text)]
    assert [(e.level, e.code, e.text) for e in faults] == [
        ("error", "fault", "fault TILT (mode fault)")
    ]
    codes = [e.code for e in events]
    assert "mode_change" not in codes  # the robot's event and the frame's mode are one line
    assert codes.count("mode") == len({e.text for e in events if e.code == "mode"})
    terminal = [r.getMessage() for r in caplog.records if r.name == "groundstation.session"]
    assert [line for line in terminal if "TILT" in line] == ["robot/fault: fault TILT (mode fault)"]

    # A parameter hash is said in hex only (the robot's PARAMS_APPLIED carries it as arg).
    applied = [e for e in events if e.code == "params_applied"]
    assert applied and all(e.level == "debug" for e in applied)
    for _, e in session.snapshot().events:
        for number in re.findall(r"\b\d{7,}\b", e.text):
            pytest.fail(f"a long decimal number in {e.source}/{e.code}: {e.text!r} ({number})")
        if "hash" in e.text:
            assert re.search(r"hash 0x[0-9a-f]{8}", e.text), e.text

    with open_recording(path) as recording:
        overview = recording.load_overview(rebuild=True)
    assert overview is not None
    logged = [(e.name, e.message) for e in overview.events if "TILT" in e.message]
    assert logged == [("robot.fault", "fault TILT (mode fault)")]
    jumps = [ev for ev in timeline_events(overview) if ev.kind == "fault"]
    assert [ev.label for ev in jumps] == ["fault: fault TILT (mode fault)"]
