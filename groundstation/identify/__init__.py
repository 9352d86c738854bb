"""Identification: the plant fitted to a recording, and the run that records it.

``load_session`` reads a recording's armed telemetry (or says in one line why it cannot
be trusted), ``fit_plant`` fits the wheeled model's ``a21``, ``b2`` and the drive's
friction with their uncertainty and a validation on held-out data,
``write_identified_robot`` writes a robot file whose model has the identified ``a21``
and ``b2``, and ``run_identification`` records an identification run of the simulated
robot. See ``README.md`` here.
"""

from groundstation.identify.data import ArmedTelemetry as ArmedTelemetry
from groundstation.identify.data import IdentifyError as IdentifyError
from groundstation.identify.data import load_session as load_session
from groundstation.identify.fit import PlantFit as PlantFit
from groundstation.identify.fit import fit_plant as fit_plant
from groundstation.identify.robot_file import body_from_plant as body_from_plant
from groundstation.identify.robot_file import write_identified_robot as write_identified_robot
from groundstation.identify.run import Excitation as Excitation
from groundstation.identify.run import IdentificationRun as IdentificationRun
from groundstation.identify.run import run_identification as run_identification

__all__ = [
    "ArmedTelemetry",
    "Excitation",
    "IdentificationRun",
    "IdentifyError",
    "PlantFit",
    "body_from_plant",
    "fit_plant",
    "load_session",
    "run_identification",
    "write_identified_robot",
]
