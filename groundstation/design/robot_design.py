"""Designs from a robot file: its model (wheeled or cart) and its ``[control]`` weights.

This module owns the one path from a :class:`~groundstation.robot.Robot` to
gains, used by ``groundstation design --robot`` and by the commands that arm
a simulated robot with the gains its file designs.
"""

from __future__ import annotations

from groundstation.design.lqr import POSITION_HOLD_WEIGHTS, LqrDesign, design_lqr
from groundstation.design.model import (
    Dynamics,
    LinearModel,
    WheeledParams,
    full_model,
    reduced_model,
    wheeled_model,
)
from groundstation.errors import DesignError
from groundstation.robot import Robot

__all__ = ["design_for_robot", "robot_model", "robot_models", "robot_states", "robot_weights"]


def robot_model(robot: Robot, n_states: int, dynamics: Dynamics = "wheeled") -> LinearModel:
    """The robot's linear model: the wheeled robot, or the paper's cart-pendulum on its numbers.

    Parameters
    ----------
    robot : Robot
        A robot file.
    n_states : {2, 4}
        ``[phi, phi_dot]`` or ``[x, x_dot, phi, phi_dot]``.
    dynamics : {"wheeled", "cart"}, optional
        ``cart`` ignores the wheel radius, gear and inertias of the drive.

    Raises
    ------
    DesignError
        For an unknown model or a number of states other than 2 or 4.

    """
    params = WheeledParams.from_robot(robot)
    if dynamics == "wheeled":
        return wheeled_model(params, n_states)
    if dynamics == "cart":
        if n_states == 2:
            return reduced_model(params.body_base)
        if n_states == 4:
            return full_model(params.body_base)
        raise DesignError(f"the model has 2 or 4 states, not {n_states}")
    raise DesignError(f"the model is wheeled or cart, not {dynamics!r}")


def robot_models(robot: Robot, dynamics: Dynamics = "wheeled") -> tuple[LinearModel, LinearModel]:
    """The robot's 2-state and 4-state models: what the station checks gains on."""
    return robot_model(robot, 2, dynamics), robot_model(robot, 4, dynamics)


def robot_states(robot: Robot) -> int:
    """4 when the file's ``[control]`` weights position (``q_x`` or ``q_xdot`` > 0), else 2."""
    control = robot.control
    return 4 if control.q_x > 0.0 or control.q_xdot > 0.0 else 2


def robot_weights(robot: Robot, n_states: int) -> tuple[tuple[float, ...], float]:
    """The diagonal of ``Q`` and ``R`` from the file's ``[control]``.

    For 4 states with no position weight in the file (``q_x = q_xdot = 0``:
    position hold off), the gentle preset's ``q_x``, ``q_xdot``
    (:data:`~groundstation.design.lqr.POSITION_HOLD_WEIGHTS`): the 4-state
    design with ``q_x = 0`` leaves the position uncontrolled and is refused.
    """
    c = robot.control
    if n_states == 2:
        return (c.q11, c.q22), c.r
    if c.q_x == 0.0 and c.q_xdot == 0.0:
        return (POSITION_HOLD_WEIGHTS[0], POSITION_HOLD_WEIGHTS[1], c.q11, c.q22), c.r
    return (c.q_x, c.q_xdot, c.q11, c.q22), c.r


def design_for_robot(
    robot: Robot,
    *,
    states: int | None = None,
    model: Dynamics = "wheeled",
    rate_hz: float | None = None,
) -> LqrDesign:
    """The LQR design of a robot file's weights on its model.

    Parameters
    ----------
    robot : Robot
        A robot file.
    states : {2, 4}, optional
        None: 4 when the file's ``q_x`` or ``q_xdot`` is > 0, else 2 (the paper's law).
    model : {"wheeled", "cart"}, optional
        The wheeled robot (default) or the paper's cart-pendulum on the same numbers.
    rate_hz : float, optional
        A discrete design at this loop rate (e.g. ``robot.control.loop_hz``);
        None: continuous, as the paper and the UI's Tune tab.

    Returns
    -------
    LqrDesign

    Raises
    ------
    DesignError
        A design that must not be sent (see :func:`~groundstation.design.lqr.design_lqr`).

    Examples
    --------
    >>> from groundstation.robot import load_robot
    >>> design = design_for_robot(load_robot())
    >>> design.model.dynamics, [round(k, 2) for k in design.K]
    ('wheeled', [31.86, 4.93])
    >>> [round(k, 4) for k in design_for_robot(load_robot(), model="cart").K]
    [29.6942, 4.1158]

    """
    n_states = robot_states(robot) if states is None else states
    linear = robot_model(robot, n_states, model)
    q, r = robot_weights(robot, n_states)
    return design_lqr(q, r, model=linear, rate_hz=rate_hz)
