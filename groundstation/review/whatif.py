"""Kalman what-if: another ``(Q_angle, Q_bias, R)`` over a recorded time range.

The inputs are what the robot's own filter consumed, frame by frame:
``acc_angle_deg`` (the accelerometer angle) and ``gyro_rate_dps``, with the
loop's dt from the robot's clock (``t_mcu_us``), as recorded in
``/telemetry``. The filter itself is ``groundstation.design.kalman_preview``
(filterpy), started from the robot's estimate at the range's first frame
so that the candidate and the robot start level; the result is overlaid
on what the robot computed (``kf_angle_deg``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from groundstation.design.kalman_preview import KalmanPreview, KalmanTuning, preview_kalman
from groundstation.errors import DesignError
from groundstation.review.timeline import FloatArray, ReviewFile

__all__ = ["MAX_WHATIF_S", "WhatIf", "what_if"]

MAX_WHATIF_S = 120.0
"""Longest range (s): 60 000 filterpy steps at 500 Hz take a few seconds."""


@dataclass(frozen=True, slots=True)
class WhatIf:
    """A candidate tuning run over a recorded range.

    Attributes
    ----------
    t_s : ndarray
        Station time of each frame (s since the recording's start).
    acc_angle_deg, robot_angle_deg : ndarray
        The accelerometer angle and what the robot's filter estimated.
    preview : KalmanPreview
        The candidate's estimate, innovations and their statistics.

    """

    start_s: float
    end_s: float
    t_s: FloatArray
    acc_angle_deg: FloatArray
    robot_angle_deg: FloatArray
    preview: KalmanPreview

    def markdown(self) -> str:
        """Innovation statistics and the distance to the robot's estimate."""
        s = self.preview.stats
        tuning = self.preview.tuning
        lines = [
            f"**Q_angle** {tuning.q_angle:g}, **Q_bias** {tuning.q_bias:g}, **R** {tuning.r:g} "
            f"over {self.start_s:.2f}-{self.end_s:.2f} s ({s.count} frames)",
            f"innovation mean {s.mean_deg:+.4f} deg, std {s.std_deg:.4f} deg",
            f"NIS mean {s.nis_mean:.3f} (1 = consistent), within 2 sigma "
            f"{100 * s.fraction_within_2sigma:.1f} % (95.4 % expected)",
        ]
        if self.preview.rms_vs_robot_deg is not None:
            lines.append(
                f"vs the robot: RMS {self.preview.rms_vs_robot_deg:.4f} deg, "
                f"max {self.preview.max_abs_vs_robot_deg:.4f} deg"
            )
        return "  \n".join(lines)


def what_if(review: ReviewFile, start_s: float, end_s: float, tuning: KalmanTuning) -> WhatIf:
    """Run ``tuning`` over the frames in ``[start_s, end_s)``.

    Parameters
    ----------
    review : ReviewFile
        The recording.
    start_s, end_s : float
        The range (s since the recording's start), at most ``MAX_WHATIF_S`` long.
    tuning : KalmanTuning
        The candidate (checked against the firmware's bounds when built).

    Returns
    -------
    WhatIf

    Raises
    ------
    DesignError
        The range is empty, too long, or holds fewer than 2 usable frames.

    """
    if not end_s > start_s:
        raise DesignError(f"the range {start_s:g}-{end_s:g} s is empty")
    if end_s - start_s > MAX_WHATIF_S:
        raise DesignError(
            f"the range is {end_s - start_s:.0f} s long; at most {MAX_WHATIF_S:.0f} s"
        )
    w = review.window(start_s, end_s)
    acc = w.col("acc_angle_deg")
    gyro = w.col("gyro_rate_dps")
    robot = w.col("kf_angle_deg")
    bias = w.col("kf_bias_dps")
    t_mcu = w.t_mcu_s
    ok = np.isfinite(acc) & np.isfinite(gyro) & np.isfinite(robot) & np.isfinite(t_mcu)
    # Frames lost on the link leave a longer dt, which the filter takes as it is.
    ok[1:] &= np.diff(t_mcu) > 0
    if int(ok.sum()) < 2:
        raise DesignError(
            f"the range {start_s:.2f}-{end_s:.2f} s holds {int(ok.sum())} usable frames; "
            "a what-if needs at least 2 (is there /telemetry?)"
        )
    first = int(np.flatnonzero(ok)[0])
    bias0 = float(bias[first]) if np.isfinite(bias[first]) else 0.0
    preview = preview_kalman(
        acc[ok],
        gyro[ok],
        t_s=t_mcu[ok],
        tuning=tuning,
        kf_angle_deg=robot[ok],
        initial_angle_deg=float(robot[first]),
        initial_bias_dps=bias0,
    )
    return WhatIf(start_s, end_s, w.t_s[ok], acc[ok], robot[ok], preview)
