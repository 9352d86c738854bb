"""Gain design and filter preview for the paper's balancing robot.

``model`` holds the paper's plant (Table 1) and its linear models (the
paper's cart-pendulum and the wheeled robot), ``robot_design`` designs from a
robot file (its model and its ``[control]`` weights), ``lqr``
designs and validates gains with python-control, ``kalman_preview`` runs a
candidate Kalman tuning over recorded IMU data with filterpy, ``friction``
identifies the cart friction ``b`` from a recording, ``bounds`` reads the
firmware's parameter bounds from ``protocol.spec``, and ``report`` is the
``groundstation design`` command's output. See ``README.md`` here.
"""

from groundstation.design.friction import FrictionFit as FrictionFit
from groundstation.design.friction import identify_friction as identify_friction
from groundstation.design.kalman_preview import PAPER_KALMAN_TUNING as PAPER_KALMAN_TUNING
from groundstation.design.kalman_preview import InnovationStats as InnovationStats
from groundstation.design.kalman_preview import KalmanPreview as KalmanPreview
from groundstation.design.kalman_preview import KalmanTuning as KalmanTuning
from groundstation.design.kalman_preview import preview_kalman as preview_kalman
from groundstation.design.lqr import POSITION_HOLD_STIFF_WEIGHTS as POSITION_HOLD_STIFF_WEIGHTS
from groundstation.design.lqr import POSITION_HOLD_WEIGHTS as POSITION_HOLD_WEIGHTS
from groundstation.design.lqr import Check as Check
from groundstation.design.lqr import GainCheck as GainCheck
from groundstation.design.lqr import LqrDesign as LqrDesign
from groundstation.design.lqr import design_lqr as design_lqr
from groundstation.design.lqr import validate_gains as validate_gains
from groundstation.design.model import DEFAULT_FRICTION_N_S_PER_M as DEFAULT_FRICTION_N_S_PER_M
from groundstation.design.model import PAPER_PLANT as PAPER_PLANT
from groundstation.design.model import Dynamics as Dynamics
from groundstation.design.model import LinearModel as LinearModel
from groundstation.design.model import PlantParams as PlantParams
from groundstation.design.model import WheeledParams as WheeledParams
from groundstation.design.model import full_model as full_model
from groundstation.design.model import model_for_states as model_for_states
from groundstation.design.model import reduced_model as reduced_model
from groundstation.design.model import wheeled_model as wheeled_model
from groundstation.design.report import design_to_dict as design_to_dict
from groundstation.design.robot_design import design_for_robot as design_for_robot
from groundstation.design.robot_design import robot_model as robot_model
