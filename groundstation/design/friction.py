r"""Identify the cart friction ``b`` of eq. (1) from a recording.

The paper gives no value for ``b``; the 4-state design needs one. This
module fits it by least squares to the cart equation (7) of the paper,

.. math:: (M + m)\,\ddot x + b\,\dot x - m l\,\ddot\phi = u
          \quad\Longrightarrow\quad
          \underbrace{u - (M + m)\,\ddot x + m l\,\ddot\phi}_{y} = b\,\dot x ,

so ``b = (x_dot . y) / (x_dot . x_dot)`` over the samples, with the
derivatives taken by a Savitzky-Golay filter (a local cubic fit, which
differentiates the encoder position and the filtered tilt without
amplifying their quantisation noise the way finite differences do).

What ``b`` then means: everything in the drive that opposes velocity in
proportion to it, for the same u. With u a commanded force turned into PWM
duty, the motors' back-EMF (force falls as the wheels speed up at a given
duty) is part of it, on top of rolling and gearbox friction; that is what
the model needs, since the controller commands u the same way.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.signal import savgol_filter

from groundstation.design.model import PAPER_PLANT, PlantParams
from groundstation.errors import DesignError

__all__ = ["MIN_VELOCITY_RMS_M_S", "FrictionFit", "identify_friction"]

FloatArray = NDArray[np.float64]

MIN_VELOCITY_RMS_M_S = 0.02
"""Below this RMS wheel speed over the used samples the fit is refused as unidentifiable."""


@dataclass(frozen=True, slots=True)
class FrictionFit:
    """The least-squares estimate of ``b`` and how well eq. (7) explains the data.

    Parameters
    ----------
    b_n_s_per_m : float
        Estimated viscous friction, N s/m (may come out slightly negative on
        poor data; clamp before using it in :class:`PlantParams`).
    std_error_n_s_per_m : float
        Standard error of the estimate (white-residual assumption), N s/m.
    residual_rms_n : float
        RMS of ``y - b x_dot``, N.
    velocity_rms_m_s : float
        RMS of ``x_dot`` over the used samples (the excitation), m/s.
    samples_used : int
        Samples in the fit (edges and saturated samples are left out).

    """

    b_n_s_per_m: float
    std_error_n_s_per_m: float
    residual_rms_n: float
    velocity_rms_m_s: float
    samples_used: int


def _series(name: str, values: ArrayLike, n: int | None) -> FloatArray:
    array = np.asarray(values, dtype=np.float64)
    if array.ndim != 1:
        raise DesignError(f"{name} must be one-dimensional, got shape {array.shape}")
    if n is not None and array.size != n:
        raise DesignError(f"{name} has {array.size} samples, t_s {n}")
    bad = np.flatnonzero(~np.isfinite(array))
    if bad.size:
        raise DesignError(f"{name}[{int(bad[0])}] = {array[bad[0]]} is not finite")
    return array


def identify_friction(
    t_s: ArrayLike,
    x_m: ArrayLike,
    phi_rad: ArrayLike,
    u_n: ArrayLike,
    *,
    plant: PlantParams = PAPER_PLANT,
    u_max_n: float | None = None,
    window_s: float = 0.1,
) -> FrictionFit:
    """Fit ``b`` of eq. (7) to recorded position, tilt and input.

    Parameters
    ----------
    t_s : array_like, shape (n,)
        Sample times, s; near-uniform (the loop period, jitter < 20 %).
    x_m : array_like, shape (n,)
        Cart position, m (mean of both encoders, telemetry ``enc_left``,
        ``enc_right`` / ``enc_cpr`` * 2 pi * ``wheel_radius_m``).
    phi_rad : array_like, shape (n,)
        Tilt, rad, positive leaning backward (telemetry ``kf_angle_deg`` in rad).
    u_n : array_like, shape (n,)
        Commanded input, N (telemetry ``u``).
    plant : PlantParams, optional
        ``M``, ``m``, ``l`` used in eq. (7); Table 1 by default.
    u_max_n : float, optional
        The firmware's ``u_max``: samples with ``|u| >= u_max`` are left out
        (the drive delivered less than commanded).
    window_s : float, optional
        Length of the Savitzky-Golay window, s (default 0.1 s).

    Returns
    -------
    FrictionFit

    Raises
    ------
    DesignError
        If the series are not finite, one-dimensional and of equal length,
        the sampling is not near-uniform, the window is too short for the
        filter, or the robot barely moved (velocity RMS below
        :data:`MIN_VELOCITY_RMS_M_S`): without motion ``b`` is not identifiable.

    Notes
    -----
    How to record for it: with the robot balancing (either mode), push it
    back and forth or let position hold bring it back from a few pushes, for
    at least 10 s with wheel speeds of 0.1 m/s or more; the more the wheels
    move, the better ``b`` is determined (``std_error_n_s_per_m``).

    """
    times = _series("t_s", t_s, None)
    n = times.size
    x = _series("x_m", x_m, n)
    phi = _series("phi_rad", phi_rad, n)
    u = _series("u_n", u_n, n)
    steps = np.diff(times)
    if n < 3 or np.any(steps <= 0.0):
        raise DesignError("t_s must have at least 3 strictly increasing samples")
    dt = float(np.median(steps))
    if np.any(np.abs(steps - dt) > 0.2 * dt):
        raise DesignError(f"t_s is not near-uniform (median step {dt:g} s, jitter > 20 %)")
    if not (math.isfinite(window_s) and window_s > 0.0):
        raise DesignError(f"window_s = {window_s} must be finite and > 0")
    half = round(window_s / dt / 2.0)
    window = 2 * half + 1
    if window < 5 or window > n:
        raise DesignError(
            f"a {window_s:g} s window is {window} samples; it needs 5..{n} (the recording's length)"
        )
    x_dot = savgol_filter(x, window, 3, deriv=1, delta=dt)
    x_ddot = savgol_filter(x, window, 3, deriv=2, delta=dt)
    phi_ddot = savgol_filter(phi, window, 3, deriv=2, delta=dt)

    used = np.zeros(n, dtype=bool)
    used[half : n - half] = True  # the edges of a Savitzky-Golay fit extrapolate
    if u_max_n is not None:
        used &= np.abs(u) < u_max_n
    v = np.asarray(x_dot[used], dtype=np.float64)
    y = np.asarray(
        u[used] - (plant.M + plant.m) * x_ddot[used] + plant.m * plant.l * phi_ddot[used],
        dtype=np.float64,
    )
    count = int(v.size)
    if count < 10:
        raise DesignError(
            f"only {count} of {n} samples are usable (edges of the window, |u| >= u_max): "
            "b cannot be identified from this recording"
        )
    velocity_rms = float(np.sqrt(np.mean(v**2)))
    if velocity_rms < MIN_VELOCITY_RMS_M_S:
        raise DesignError(
            f"the wheels barely moved (x_dot RMS {velocity_rms:.3g} m/s over {count} samples, "
            f"needs >= {MIN_VELOCITY_RMS_M_S:g}): b cannot be identified from this recording"
        )
    vv = float(v @ v)
    b = float(v @ y) / vv
    residual = y - b * v
    residual_rms = float(np.sqrt(np.mean(residual**2)))
    std_error = residual_rms / math.sqrt(vv)
    return FrictionFit(
        b_n_s_per_m=b,
        std_error_n_s_per_m=std_error,
        residual_rms_n=residual_rms,
        velocity_rms_m_s=velocity_rms,
        samples_used=count,
    )
