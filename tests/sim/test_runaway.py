"""The runaway guard on the real firmware ELF in simavr.

On the paper's ideal force source the paper's 2-state law does not hold x: after a
push the robot rolls off ever faster (0.5 m/s 5 s after a 1 rad/s push, 2.5 m/s
after ~50 s, then the encoders' interrupts overrun the loop: FAULT OVERRUN after
~150 m, measured with the firmware before the guard). The guard latches FAULT
RUNAWAY while the wheels are beyond ``wheel_speed_max_mps`` for ``runaway_ms``,
motors off, long before the loop is in danger.
"""

from __future__ import annotations

import subprocess
import sys

import msgspec
import pytest

from groundstation.sim import SimConfig, SimulatedRobot, ensure_firmware
from protocol import messages as msg
from protocol.spec import Command, CommandStatus, EventCode, Fault, Mode, ParamStatus

from .station import Station

pytestmark = pytest.mark.sim

LIMIT_MPS = 0.35
SUSTAIN_MS = 200


def test_a_robot_rolling_off_beyond_the_limit_faults_runaway_not_overrun() -> None:
    robot = SimulatedRobot(
        ensure_firmware(),
        config=SimConfig(seed=2, tilt_deg=3.0, motor_model="ideal_force"),
        fast=True,
    )
    station = Station(robot, truth_hz=200.0)
    try:
        station.wait_for(lambda: any(t.mode == Mode.READY for t in station.telemetry()))
        params = msgspec.structs.replace(
            msg.Params.defaults(),
            drive_mode=0,  # duty = u / u_max: the force source's own drive
            wheel_speed_max_mps=LIMIT_MPS,
            runaway_ms=SUSTAIN_MS,
        )
        assert station.set_params(params).status == ParamStatus.OK
        assert station.command(Command.ARM).status == CommandStatus.OK
        released = float(robot.wait_event("released", timeout_s=30)["t"])
        station.wait_t(released + 1.0)
        # Balancing, slower than the limit: armed.
        assert station.telemetry()[-1].mode == Mode.ARMED
        robot.push(1.0)
        pushed = station.t_s()
        station.wait_for(lambda: station.telemetry()[-1].mode == Mode.FAULT, timeout_s=120)
        tel = station.telemetry()
        first = next(t for t in tel if t.mode == Mode.FAULT)
        assert first.fault == Fault.RUNAWAY
        fault_t = first.t_us * 1e-6
        assert pushed < fault_t < pushed + 20.0
        events = station.messages(msg.Event)
        assert any(e.code == EventCode.FAULT and e.arg == Fault.RUNAWAY for e in events)
        # The wheels were beyond the limit when it latched, and the loop was never late.
        near = [s for s in station.truth if fault_t - 0.3 <= s.t_sim_s <= fault_t]
        assert near
        assert max(abs(s.x_dot_mps) for s in near) > LIMIT_MPS
        assert tel[-1].overruns == tel[0].overruns
        # Motors off from that frame on.
        after = [t for t in tel if t.t_us >= first.t_us]
        assert all(t.duty_left == 0 and t.duty_right == 0 for t in after)
    finally:
        station.close()
        robot.close()


@pytest.mark.slow
def test_the_readmes_run_ends_balanced_or_runaway_never_overrun() -> None:
    # The reproduction, on the ideal force source where it ran away (fault overrun
    # after ~153 m before the guard), and on the default DC robot.
    for extra in ([], ["--motor-model", "ideal_force"]):
        cmd = [
            sys.executable,
            "-m",
            "groundstation",
            "sim",
            "--headless",
            "--duration",
            "90",
            "--push",
            "6:1.0",
            "--fast",
            *extra,
        ]
        run = subprocess.run(cmd, capture_output=True, text=True, timeout=900, check=False)
        out = run.stdout + run.stderr
        final = next(line for line in out.splitlines() if line.startswith("final mode"))
        assert "overrun" not in final, out[-2000:]
        assert final in {"final mode armed, fault none", "final mode fault, fault runaway"}, final
