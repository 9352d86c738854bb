"""The validation plot: held-out pitch rate, measured and as the identified model predicts it."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from groundstation.identify.data import IdentifyError
from groundstation.identify.fit import PREDICT_HORIZON_S, PlantFit

__all__ = ["PLOT_SPAN_S", "write_validation_plot"]

PLOT_SPAN_S = 4.0
"""The plot shows the first held-out seconds: longer spans crowd the restarts together."""


def write_validation_plot(fit: PlantFit, out: Path) -> Path:
    """Write the held-out prediction as a PNG to ``out``; returns ``out``.

    Raises
    ------
    IdentifyError
        The fit kept no prediction, or the file cannot be written.

    """
    from groundstation.review.png import PlotSeries, plot_png

    prediction = fit.prediction
    if prediction is None or prediction.t_s.size < 2:
        raise IdentifyError("the fit has no held-out prediction to plot")
    t = prediction.t_s
    shown = t <= t[0] + PLOT_SPAN_S
    t, measured, predicted = (
        t[shown],
        prediction.measured_rad_s[shown],
        prediction.predicted_rad_s[shown],
    )
    # A gap between held-out stretches is drawn as a gap, not a line across it.
    breaks = np.flatnonzero(np.diff(t) > 2.0 * float(np.median(np.diff(t)))) + 1
    t = np.insert(t, breaks, t[breaks - 1])
    measured = np.insert(measured, breaks, np.nan)
    predicted = np.insert(predicted, breaks, np.nan)
    png = plot_png(
        t,
        [
            PlotSeries("MEASURED PHI_DOT (RAD/S)", measured, "#0072b2"),
            PlotSeries(
                f"MODEL, FROM THE MEASUREMENT EVERY {PREDICT_HORIZON_S:g} S", predicted, "#d55e00"
            ),
        ],
        title=f"HELD-OUT DATA: A21 {fit.a21:.2f}, B2 {fit.b2:.3f}",
        x_label="T (S)",
    )
    try:
        out.write_bytes(png)
    except OSError as exc:
        raise IdentifyError(f"cannot write {out}: {exc.strerror or exc}") from None
    return out
