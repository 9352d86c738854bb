"""The design part (``groundstation.design``) as the tuning panel's ``Designer``.

A design that fails a check is not an exception here but a preview with a
reason, because the panel shows the reason next to the sliders *before*
anything can be sent.

The LQR designs are remembered (the newest few hundred weight sets): the
preview of a slider's value, the live candidate and the Apply of the same
value then cost one design, and a drag back over values already seen none.
"""

from __future__ import annotations

import threading
from collections import OrderedDict
from collections.abc import Callable

from groundstation.design.lqr import design_lqr, validate_gains
from groundstation.design.model import Dynamics, LinearModel, model_for_states
from groundstation.errors import DesignError
from groundstation.robot import Robot
from groundstation.ui.controller import GainPreview

CACHE_SIZE = 256


class StationDesigner:
    """Continuous LQR of the robot's models: 2 states (the paper's law) and 4 (position hold).

    Without models, the paper's cart-pendulum (reduced: Tables 2 and 3; full); a
    robot file's come from :meth:`for_robot`. Thread-safe: the preview thread,
    viser's callbacks and the UI loop share one.
    """

    def __init__(
        self,
        *,
        model2: LinearModel | None = None,
        model4: LinearModel | None = None,
        cache_size: int = CACHE_SIZE,
    ) -> None:
        self._model2 = model2 if model2 is not None else model_for_states(2)
        self._model4 = model4 if model4 is not None else model_for_states(4)
        self._cache: OrderedDict[tuple[float, ...], GainPreview] = OrderedDict()
        self._cache_size = cache_size
        self._cache_lock = threading.Lock()
        self.designs = 0  # LQR designs computed (not answered from the cache)

    @classmethod
    def for_robot(cls, robot: Robot, dynamics: Dynamics = "wheeled") -> StationDesigner:
        """The designer of a robot file's robot (wheeled on DC motors; cart for the ideal force)."""
        from groundstation.design.robot_design import robot_model

        return cls(model2=robot_model(robot, 2, dynamics), model4=robot_model(robot, 4, dynamics))

    def _cached(self, key: tuple[float, ...], design: Callable[[], GainPreview]) -> GainPreview:
        with self._cache_lock:
            hit = self._cache.get(key)
            if hit is not None:
                self._cache.move_to_end(key)
                return hit
        result = design()  # outside the lock: a design takes milliseconds
        with self._cache_lock:
            self.designs += 1
            self._cache[key] = result
            while len(self._cache) > self._cache_size:
                self._cache.popitem(last=False)
        return result

    def lqr(self, q11: float, q22: float, r: float) -> GainPreview:
        """Design and check; ``reason`` set when the station would refuse it."""
        return self._cached((q11, q22, r), lambda: self._lqr(q11, q22, r))

    def lqr4(self, q_x: float, q_xdot: float, q11: float, q22: float, r: float) -> GainPreview:
        """The 4-state design of the full model, ``Q = diag(q_x, q_xdot, Q11, Q22)``, R."""
        return self._cached(
            (q_x, q_xdot, q11, q22, r), lambda: self._lqr4(q_x, q_xdot, q11, q22, r)
        )

    def _lqr(self, q11: float, q22: float, r: float) -> GainPreview:
        try:
            d = design_lqr((q11, q22), r, model=self._model2)
        except DesignError as exc:
            return GainPreview(q11, q22, r, None, None, (), False, None, None, None, str(exc))
        k1, k2 = d.gains["k_phi"], d.gains["k_phidot"]
        return GainPreview(
            q11, q22, r, k1, k2, d.poles, d.stable, d.settling_time_s, d.cost_x0, d.P, None
        )

    def _lqr4(self, q_x: float, q_xdot: float, q11: float, q22: float, r: float) -> GainPreview:
        try:
            d = design_lqr((q_x, q_xdot, q11, q22), r, model=self._model4)
        except DesignError as exc:
            return GainPreview(
                q11, q22, r, None, None, (), False, None, None, None, str(exc),
                q_x=q_x, q_xdot=q_xdot, mode="position_hold",
            )  # fmt: skip
        g = d.gains
        return GainPreview(
            q11, q22, r, g["k_phi"], g["k_phidot"], d.poles, d.stable, d.settling_time_s,
            d.cost_x0, d.P, None,
            k_x=g["k_x"], k_xdot=g["k_xdot"], q_x=q_x, q_xdot=q_xdot, mode="position_hold",
        )  # fmt: skip

    def check_k(self, k1: float, k2: float) -> GainPreview:
        """Check expert gains on the nominal model (the paper's 2-state law)."""
        try:
            c = validate_gains((0.0, 0.0, k1, k2), model=self._model2)
        except DesignError as exc:
            return GainPreview(None, None, None, k1, k2, (), False, None, None, None, str(exc))
        return GainPreview(
            None, None, None, k1, k2, c.poles, c.stable, c.settling_time_s, None, None, None
        )

    def check_k4(self, k_x: float, k_xdot: float, k1: float, k2: float) -> GainPreview:
        """Check expert position-hold gains on the full model (all four states must settle)."""
        try:
            c = validate_gains((k_x, k_xdot, k1, k2), model=self._model4)
        except DesignError as exc:
            return GainPreview(
                None, None, None, k1, k2, (), False, None, None, None, str(exc),
                k_x=k_x, k_xdot=k_xdot, mode="position_hold",
            )  # fmt: skip
        return GainPreview(
            None, None, None, k1, k2, c.poles, c.stable, c.settling_time_s, None, None, None,
            k_x=k_x, k_xdot=k_xdot, mode="position_hold",
        )  # fmt: skip
