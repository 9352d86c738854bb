"""The Kalman preview: a candidate (Q_angle, Q_bias, R) over the last seconds of raw data.

Runs ``groundstation.design.kalman_preview.preview_kalman`` (filterpy) on
the accelerometer angle and gyro rate the robot sent, and compares the
result with what the robot's own filter estimated over the same samples.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.design.kalman_preview import KalmanTuning, preview_kalman
from groundstation.errors import DesignError
from groundstation.ui.decimate import minmax_envelope
from groundstation.ui.live_model import FloatArray, LiveModel


@dataclass(frozen=True, slots=True)
class KalmanPreviewResult:
    """Markdown summary and the (decimated) curves to plot."""

    text: str
    curves: tuple[FloatArray, ...] | None  # (t, acc, robot kf, candidate)


def run_preview(
    model: LiveModel,
    q_angle: float,
    q_bias: float,
    r_measure: float,
    seconds: float,
    *,
    max_points: int = 400,
) -> KalmanPreviewResult:
    """Filter the last ``seconds`` of raw IMU data with a candidate tuning."""
    w = model.window(seconds)
    if w.size < 20:
        return KalmanPreviewResult("**No data:** need telemetry first", None)
    try:
        tuning = KalmanTuning(q_angle=q_angle, q_bias=q_bias, r=r_measure)
        p = preview_kalman(
            w.col("acc_angle_deg"),
            w.col("gyro_rate_dps"),
            t_s=w.col("t_s"),
            tuning=tuning,
            kf_angle_deg=w.col("kf_angle_deg"),
            initial_angle_deg=float(w.col("kf_angle_deg")[0]),
            initial_bias_dps=float(w.col("kf_bias_dps")[0]),
        )
    except DesignError as exc:
        return KalmanPreviewResult(f"**Refused:** {exc}", None)
    s = p.stats
    text = (
        f"Candidate Q_angle = {q_angle:g}, Q_bias = {q_bias:g}, R = {r_measure:g} over the last "
        f"{w.col('t_s')[-1] - w.col('t_s')[0]:.1f} s ({s.count} samples):  \n"
        f"innovation mean {s.mean_deg:+.3f} deg, std {s.std_deg:.3f} deg, "
        f"NIS {s.nis_mean:.2f} (1 = consistent), "
        f"within 2 sigma {100 * s.fraction_within_2sigma:.0f} %"
    )
    if p.rms_vs_robot_deg is not None:
        text += (
            f"  \nvs the robot's filter: RMS {p.rms_vs_robot_deg:.3f} deg, "
            f"max {p.max_abs_vs_robot_deg:.3f} deg"
        )
    t = w.col("t_s") - w.col("t_s")[-1]
    d = minmax_envelope(
        t,
        (w.col("acc_angle_deg"), w.col("kf_angle_deg"), np.asarray(p.angle_deg)),
        max_points,
        first_index=w.first_index,
    )
    return KalmanPreviewResult(text, d.as_uplot())
