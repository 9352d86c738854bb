"""The design part (``groundstation.design``) as the tuning panel's ``Designer``.

A design that fails a check is not an exception here but a preview with a
reason, because the panel shows the reason next to the sliders *before*
anything can be sent.
"""

from __future__ import annotations

from groundstation.design.lqr import design_lqr, validate_gains
from groundstation.errors import DesignError
from groundstation.ui.controller import GainPreview


class StationDesigner:
    """Continuous LQR of the paper's reduced model (the paper's K; Tables 2 and 3)."""

    def lqr(self, q11: float, q22: float, r: float) -> GainPreview:
        """Design and check; ``reason`` set when the station would refuse it."""
        try:
            d = design_lqr((q11, q22), r)
        except DesignError as exc:
            return GainPreview(q11, q22, r, None, None, (), False, None, None, None, str(exc))
        k1, k2 = d.gains["k_phi"], d.gains["k_phidot"]
        return GainPreview(
            q11, q22, r, k1, k2, d.poles, d.stable, d.settling_time_s, d.cost_x0, d.P, None
        )

    def check_k(self, k1: float, k2: float) -> GainPreview:
        """Check expert gains on the nominal model (the paper's 2-state law)."""
        try:
            c = validate_gains((0.0, 0.0, k1, k2))
        except DesignError as exc:
            return GainPreview(None, None, None, k1, k2, (), False, None, None, None, str(exc))
        return GainPreview(
            None, None, None, k1, k2, c.poles, c.stable, c.settling_time_s, None, None, None
        )
