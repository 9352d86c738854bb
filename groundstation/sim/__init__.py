"""The simulated robot: the real firmware ELF in simavr, on a serial port.

``SimulatedRobot`` starts ``firmware/sim/build/robot-sim`` (building it if
needed) with a firmware ELF, exposes the UART as a pty path that pyserial
opens exactly like ``/dev/ttyUSB0``, and talks to the harness's scenario
socket: hold/release (also turning the held body by hand), lift, guide (the pitch held,
the wheels rolling), push, reset, tilt, noise, IMU unplug, encoders off/on
(``set_encoders``), and the ground-truth stream (``groundstation.listener.SimTruth``).
``SimConfig`` picks the plant (``motor_model``: the wheeled robot on DC motors, or the
paper's cart on an ideal force source), its physical values and how it is miswired
(reversed motors or encoders, the IMU mounted another way; the firmware is not told);
``SimConfig.from_robot`` reads them from a robot file (its ``[sim.miswire]``).
See ``firmware/sim/README.md`` for the harness and its socket protocol.
"""

from groundstation.sim._harness import (
    DEFAULT_ELF as DEFAULT_ELF,
)
from groundstation.sim._harness import (
    HARNESS as HARNESS,
)
from groundstation.sim._harness import (
    ensure_firmware as ensure_firmware,
)
from groundstation.sim._harness import (
    ensure_harness as ensure_harness,
)
from groundstation.sim._robot import MotorModel as MotorModel
from groundstation.sim._robot import SimConfig as SimConfig
from groundstation.sim._robot import SimulatedRobot as SimulatedRobot
from groundstation.sim._robot import TruthSample as TruthSample
from groundstation.sim.headless import HeadlessSummary as HeadlessSummary
from groundstation.sim.headless import Push as Push
from groundstation.sim.headless import run_headless as run_headless

__all__ = [
    "DEFAULT_ELF",
    "HARNESS",
    "HeadlessSummary",
    "MotorModel",
    "Push",
    "SimConfig",
    "SimulatedRobot",
    "TruthSample",
    "ensure_firmware",
    "ensure_harness",
    "run_headless",
]
