"""The robot file: one TOML file that describes the physical robot.

``load_robot(path)`` reads and validates a file into a frozen :class:`Robot`
whose attributes are the file's tables and keys (``robot.body.mass_kg``);
every bad file is a :class:`~groundstation.errors.RobotFileError` with one
line naming the key and the problem. The simulator, the design, the UI and the
recordings read the same :class:`Robot`; ``robot.wiring`` is the robot's
wiring as bring-up found it (``[wiring]``), ``robot.sim.miswire`` how a
simulated robot is wired wrong on purpose (``[sim.miswire]``).
``DEFAULT_ROBOT_FILE`` is the paper's robot,
``groundstation/robots/paper.toml``, whose comments document every key.
"""

from groundstation.errors import RobotFileError as RobotFileError
from groundstation.robot._load import DEFAULT_ROBOT_FILE as DEFAULT_ROBOT_FILE
from groundstation.robot._load import load_robot as load_robot
from groundstation.robot._load import parse_robot as parse_robot
from groundstation.robot._load import robot_as_dict as robot_as_dict
from groundstation.robot._physics import GRAVITY_M_S2 as GRAVITY_M_S2
from groundstation.robot._physics import HoldCheck as HoldCheck
from groundstation.robot._physics import catch_force_n as catch_force_n
from groundstation.robot._physics import hold_check as hold_check
from groundstation.robot._physics import stall_current_a as stall_current_a
from groundstation.robot._physics import stall_force_n as stall_force_n
from groundstation.robot._types import MOUNT_NAMES as MOUNT_NAMES
from groundstation.robot._types import Base as Base
from groundstation.robot._types import Battery as Battery
from groundstation.robot._types import Body as Body
from groundstation.robot._types import Control as Control
from groundstation.robot._types import Driver as Driver
from groundstation.robot._types import Encoder as Encoder
from groundstation.robot._types import Imu as Imu
from groundstation.robot._types import Miswire as Miswire
from groundstation.robot._types import Motor as Motor
from groundstation.robot._types import Robot as Robot
from groundstation.robot._types import Sim as Sim
from groundstation.robot._types import Wiring as Wiring
