r"""Kalman preview: run a candidate filter tuning over recorded raw IMU data.

This module owns the station-side replica of the robot's tilt filter (the
paper's section III.B, the widely used angle + gyro-bias filter for the
MPU6050), built on ``filterpy.kalman.KalmanFilter``. Given a window of the
accelerometer angle, the gyro rate and the loop's dt from a recording, it
returns what a candidate ``(Q_angle, Q_bias, R)`` would have estimated, the
innovations and their statistics, and how far that is from what the robot's
own filter computed (``kf_angle_deg`` in the telemetry).

The model, in degrees and degrees per second as on the robot:

.. math::

    x = \begin{bmatrix}\theta \\ b\end{bmatrix},\quad
    x_k^- = \begin{bmatrix}1 & -\Delta t \\ 0 & 1\end{bmatrix} x_{k-1}
          + \begin{bmatrix}\Delta t \\ 0\end{bmatrix}\omega_k,\quad
    P_k^- = F P_{k-1} F^T + \begin{bmatrix}Q_\theta & 0 \\ 0 & Q_b\end{bmatrix}\Delta t

corrected with the accelerometer angle :math:`z_k` through ``H = [1, 0]``:
innovation :math:`y_k = z_k - \theta_k^-`, its variance
:math:`S_k = P^-_{k,00} + R`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass

import numpy as np
from filterpy.kalman import KalmanFilter
from numpy.typing import ArrayLike, NDArray

from groundstation.design.bounds import check_in_bounds
from groundstation.errors import DesignError

__all__ = [
    "PAPER_KALMAN_TUNING",
    "InnovationStats",
    "KalmanPreview",
    "KalmanTuning",
    "preview_kalman",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class KalmanTuning:
    """A filter tuning, checked against the firmware's bounds on construction.

    Parameters
    ----------
    q_angle : float
        Process noise of the angle, deg^2/s (PARAMS ``kf_q_angle``; the paper's Q_acc).
    q_bias : float
        Process noise of the gyro bias, (deg/s)^2/s (``kf_q_bias``; the paper's Q_gyro).
    r : float
        Variance of the accelerometer angle, deg^2 (``kf_r``).

    Raises
    ------
    DesignError
        If a value is not finite, not > 0, or outside the PARAMS bounds.

    """

    q_angle: float
    q_bias: float
    r: float

    def __post_init__(self) -> None:
        for field_name, value in (
            ("kf_q_angle", self.q_angle),
            ("kf_q_bias", self.q_bias),
            ("kf_r", self.r),
        ):
            if math.isfinite(value) and value <= 0.0:
                raise DesignError(f"Kalman {field_name} = {value:g} must be > 0")
            check_in_bounds(field_name, value, what="Kalman")


PAPER_KALMAN_TUNING = KalmanTuning(q_angle=0.001, q_bias=0.003, r=1.0)
"""The paper's best tuning (section V.A): Q_acc = 0.001, Q_gyro = 0.003, R = 1."""


@dataclass(frozen=True, slots=True)
class InnovationStats:
    """Statistics of the innovations ``y = z - H x^-`` over a window.

    For a filter whose noise model matches the data, ``y_k / sqrt(S_k)`` is
    white with unit variance: ``nis_mean`` is about 1 and
    ``fraction_within_2sigma`` about 0.954. ``nis_mean`` well above 1 means
    the filter trusts its prediction too much (Q or R too small); well below
    1, too little.

    Parameters
    ----------
    count : int
        Number of innovations.
    mean_deg : float
        Mean innovation, deg (a bias here means an unmodelled offset).
    std_deg : float
        Standard deviation of the innovations, deg.
    nis_mean : float
        Mean normalised innovation squared, ``mean(y^2 / S)``.
    fraction_within_2sigma : float
        Fraction of samples with ``|y| <= 2 sqrt(S)``.

    """

    count: int
    mean_deg: float
    std_deg: float
    nis_mean: float
    fraction_within_2sigma: float


@dataclass(frozen=True, slots=True, eq=False)
class KalmanPreview:
    """What a candidate tuning estimates over a window of recorded IMU data.

    The arrays are read-only. Compared by identity (``eq=False``): element-wise
    array comparison has no single truth value.

    Parameters
    ----------
    tuning : KalmanTuning
        The tuning that ran.
    t_s : ndarray, shape (n,)
        Time of each sample from the window's start (cumulative dt), s.
    angle_deg : ndarray, shape (n,)
        Filtered angle after each correction, deg.
    bias_dps : ndarray, shape (n,)
        Estimated gyro bias, deg/s.
    innovation_deg : ndarray, shape (n,)
        Innovation ``z - angle^-`` of each correction, deg.
    innovation_var_deg2 : ndarray, shape (n,)
        Its predicted variance ``S``, deg^2.
    stats : InnovationStats
        Statistics over the whole window.
    rms_vs_robot_deg : float or None
        RMS of ``angle_deg - kf_angle_deg`` when the robot's estimate was given.
    max_abs_vs_robot_deg : float or None
        Largest ``|angle_deg - kf_angle_deg|`` when the robot's estimate was given.

    """

    tuning: KalmanTuning
    t_s: FloatArray
    angle_deg: FloatArray
    bias_dps: FloatArray
    innovation_deg: FloatArray
    innovation_var_deg2: FloatArray
    stats: InnovationStats
    rms_vs_robot_deg: float | None
    max_abs_vs_robot_deg: float | None


def _series(name: str, values: ArrayLike) -> FloatArray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise DesignError(f"{name} must be one-dimensional, got shape {array.shape}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise DesignError(f"{name}[{int(bad[0])}] = {array[bad[0]]} is not finite")
    return array


def _time_steps(n: int, dt_s: ArrayLike | float | None, t_s: ArrayLike | None) -> FloatArray:
    """The dt of each sample: given directly, or the differences of ``t_s``."""
    if (dt_s is None) == (t_s is None):
        raise DesignError("give exactly one of dt_s (per sample or constant) and t_s")
    if t_s is not None:
        times = _series("t_s", t_s)
        if times.size != n:
            raise DesignError(f"t_s has {times.size} samples, the IMU series {n}")
        steps = np.diff(times)
        # The first sample has no predecessor in the window: it gets the next step.
        steps = np.concatenate([steps[:1], steps])
        name = "t_s steps"
    else:
        steps = np.broadcast_to(np.asarray(dt_s, dtype=np.float64), (n,)).copy()
        steps = _series("dt_s", steps)
        name = "dt_s"
    bad = np.flatnonzero(steps <= 0.0)
    if bad.size:
        raise DesignError(f"{name}[{int(bad[0])}] = {steps[bad[0]]:g} s must be > 0")
    return steps


def _run_filter(
    acc: FloatArray,
    gyro: FloatArray,
    steps: FloatArray,
    tuning: KalmanTuning,
    *,
    angle0: float,
    bias0: float,
) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Angle, bias, innovation and its variance after each predict + correct."""
    n = acc.size
    kf = KalmanFilter(dim_x=2, dim_z=1, dim_u=1)
    kf.x = np.array([[angle0], [float(bias0)]])
    kf.P = np.zeros((2, 2))
    kf.H = np.array([[1.0, 0.0]])
    kf.R = np.array([[tuning.r]])
    # Matrices that depend on dt, updated in place each step (the loop's dt jitters).
    transition = np.eye(2)
    control_in = np.zeros((2, 1))
    process = np.zeros((2, 2))

    angle = np.empty(n)
    bias = np.empty(n)
    innovation = np.empty(n)
    variance = np.empty(n)
    for k in range(n):
        dt = steps[k]
        transition[0, 1] = -dt
        control_in[0, 0] = dt
        process[0, 0] = tuning.q_angle * dt
        process[1, 1] = tuning.q_bias * dt
        kf.predict(u=gyro[k], B=control_in, F=transition, Q=process)
        kf.update(acc[k])
        angle[k] = kf.x[0, 0]
        bias[k] = kf.x[1, 0]
        innovation[k] = kf.y[0, 0]
        variance[k] = kf.S[0, 0]

    return angle, bias, innovation, variance


def preview_kalman(
    acc_angle_deg: ArrayLike,
    gyro_rate_dps: ArrayLike,
    *,
    dt_s: ArrayLike | float | None = None,
    t_s: ArrayLike | None = None,
    tuning: KalmanTuning = PAPER_KALMAN_TUNING,
    kf_angle_deg: ArrayLike | None = None,
    initial_angle_deg: float | None = None,
    initial_bias_dps: float = 0.0,
) -> KalmanPreview:
    """Run the robot's angle + bias filter with ``tuning`` over recorded samples.

    Each sample is one loop iteration of the firmware: predict with the gyro
    rate over its dt, then correct with the accelerometer angle.

    Parameters
    ----------
    acc_angle_deg : array_like, shape (n,)
        Accelerometer angle, deg (telemetry ``acc_angle_deg``).
    gyro_rate_dps : array_like, shape (n,)
        Gyro rate, deg/s (telemetry ``gyro_rate_dps``).
    dt_s : array_like or float, optional
        Loop period of each sample, or one constant period, s.
    t_s : array_like, shape (n,), optional
        Sample times instead of ``dt_s`` (e.g. telemetry ``t_us`` * 1e-6);
        the first sample gets the second's step.
    tuning : KalmanTuning, optional
        Candidate tuning; the paper's by default.
    kf_angle_deg : array_like, shape (n,), optional
        What the robot's filter estimated (telemetry ``kf_angle_deg``), for
        ``rms_vs_robot_deg``.
    initial_angle_deg : float, optional
        Starting angle; by default the first accelerometer angle.
    initial_bias_dps : float, optional
        Starting bias; 0 by default. To follow a robot that was already
        running, pass its ``kf_bias_dps`` at the window's start.

    Returns
    -------
    KalmanPreview

    Raises
    ------
    DesignError
        If a series is not one-dimensional and finite, the lengths differ,
        there are fewer than 2 samples, a dt is not > 0, neither or both of
        ``dt_s`` and ``t_s`` are given, or an initial value is not finite.

    Notes
    -----
    The covariance starts at ``P = 0`` as the firmware's ``kf_reset`` does:
    the first corrections trust the initial state, and the bias is learnt at
    the pace ``Q_bias`` allows (``sqrt(Q_bias t)`` deg/s of uncertainty after
    ``t`` seconds).

    Examples
    --------
    >>> import numpy as np
    >>> preview = preview_kalman(np.zeros(500), np.full(500, 1.5), dt_s=0.002)
    >>> bool(preview.bias_dps[-1] > 0.0)
    True

    """
    acc = _series("acc_angle_deg", acc_angle_deg)
    gyro = _series("gyro_rate_dps", gyro_rate_dps)
    n = acc.size
    if gyro.size != n:
        raise DesignError(f"gyro_rate_dps has {gyro.size} samples, acc_angle_deg {n}")
    if n < 2:
        raise DesignError(f"the window needs at least 2 samples, got {n}")
    steps = _time_steps(n, dt_s, t_s)
    robot: FloatArray | None = None
    if kf_angle_deg is not None:
        robot = _series("kf_angle_deg", kf_angle_deg)
        if robot.size != n:
            raise DesignError(f"kf_angle_deg has {robot.size} samples, acc_angle_deg {n}")
    angle0 = float(acc[0]) if initial_angle_deg is None else float(initial_angle_deg)
    if not (math.isfinite(angle0) and math.isfinite(initial_bias_dps)):
        raise DesignError("the initial angle and bias must be finite")

    angle, bias, innovation, variance = _run_filter(
        acc, gyro, steps, tuning, angle0=angle0, bias0=initial_bias_dps
    )

    normalised_sq = innovation**2 / variance
    stats = InnovationStats(
        count=n,
        mean_deg=float(np.mean(innovation)),
        std_deg=float(np.std(innovation)),
        nis_mean=float(np.mean(normalised_sq)),
        fraction_within_2sigma=float(np.mean(normalised_sq <= 4.0)),
    )
    rms: float | None = None
    worst: float | None = None
    if robot is not None:
        diff = angle - robot
        rms = float(np.sqrt(np.mean(diff**2)))
        worst = float(np.max(np.abs(diff)))
    logger.debug(
        "kalman preview %s over %d samples: NIS %.3f, within 2 sigma %.3f",
        tuning,
        n,
        stats.nis_mean,
        stats.fraction_within_2sigma,
    )
    for array in (angle, bias, innovation, variance):
        array.setflags(write=False)
    elapsed = np.cumsum(steps) - steps[0]
    elapsed.setflags(write=False)
    return KalmanPreview(
        tuning=tuning,
        t_s=elapsed,
        angle_deg=angle,
        bias_dps=bias,
        innovation_deg=innovation,
        innovation_var_deg2=variance,
        stats=stats,
        rms_vs_robot_deg=rms,
        max_abs_vs_robot_deg=worst,
    )
