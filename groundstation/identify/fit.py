r"""The plant fitted to a recording: ``a21``, ``b2``, the friction, with uncertainty.

The wheeled model's ``phi`` row (``groundstation.design.model.wheeled_model``) with the
drive's leftover Coulomb friction and a viscous term,

.. math:: \ddot\phi = a_{21}\,\phi + b_u\,u + k_c\,\mathrm{sgn}\,\omega + f\,\dot x + c_0 ,

is fitted by least squares in integral form: over windows of
:data:`WINDOW_SAMPLES` frames, the change of the measured pitch rate against the
integrals of the regressors (no second derivative of noisy data). What enters:

* ``phi``: the gyro's rate (less the Kalman filter's bias estimate) integrated, with
  the Kalman angle's slow mean added back (the Kalman angle itself lags and is pulled
  by the wheels' acceleration; the integrated gyro drifts only slowly).
* ``u``: the force the loop commanded (the frame's ``u``), known exactly and free of
  the duty's quantisation. ``b_u`` is what the loop's gain really is; the model's
  ``b2`` (per N at the wheels) is ``b_u`` over the drive's gain: the force that reached
  the wheels per N of ``u``, from what the firmware applied, per wheel
  ``eta G k_t (d V_m - k_e G omega) / (r R_a)`` with the duty ``d``, the motor voltage
  ``V_m`` (battery less the driver's drop) and the wheel's speed ``omega`` relative to
  the body from its encoder (``k_e = k_t``; a coasting wheel, duty 0, carries none),
  fitted against ``u`` over the turning samples. That needs the file's ``R_a``,
  ``k_t``, ``eta`` and ``G``: a motor gain and a plant gain cannot be told apart from
  motion alone (a force sensor could), so ``b2`` is relative to the file's motor
  constants, which bring-up measures.
* The gyro passes through the MPU6050's low-pass (DLPF_CFG 3, which the firmware
  configures: first order, 42 Hz); the regressors other than ``phi`` (itself integrated
  from the gyro) go through the same low-pass. A frame is stamped with its IMU sample's
  time: the encoders are read a period later and the duty reaches the motors after the
  loop's computing. The input's and the gyro's extra delays are chosen from small grids
  by the smallest residual.
* Only windows with the wheels turning (``|omega| >`` :data:`MIN_WHEEL_RAD_S`): a stuck
  wheel's friction holds it with whatever torque it takes, which no term models.
  Windows with a residual beyond 4 robust standard deviations (a push: an instant
  change of ``phi_dot``) are left out, in 4 rounds.

Uncertainty: the larger of the least-squares standard error and the delete-one-block
jackknife over the fit's blocks (the residual is not white). Validation: the data are
cut into 2 s blocks, every fourth block is held out of the fit, and the fitted model
predicts the held-out windows' change of pitch rate (R^2, RMS) and, restarted from the
measurement every 0.1 s, the pitch rate itself (the plot).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np
import numpy.typing as npt
from scipy.signal import lfilter

from groundstation.design.model import wheeled_model
from groundstation.identify.data import ArmedTelemetry, IdentifyError

__all__ = [
    "GYRO_DLPF_HZ",
    "MIN_WHEEL_RAD_S",
    "WINDOW_SAMPLES",
    "PlantFit",
    "Prediction",
    "fit_plant",
]

FloatArray = npt.NDArray[np.float64]
BoolArray = npt.NDArray[np.bool_]

WINDOW_SAMPLES = 10
"""Frames per fit window (20 ms at 500 Hz): short against the balance's ~0.3 s."""
GYRO_DLPF_HZ = 42.0
"""The MPU6050 gyro's low-pass at DLPF_CFG 3, the firmware's setting (datasheet)."""
MIN_WHEEL_RAD_S = 3.0
"""Wheels slower than this relative to the body may stick, and the drive's friction
compensation fades in below ~1.4 rad/s: twice that keeps both out of the fit."""
BLOCK_S = 2.0
"""Validation and jackknife blocks; every :data:`HOLDOUT_EVERY`-th is held out."""
HOLDOUT_EVERY = 4
PREDICT_HORIZON_S = 0.1
"""The validation's open-loop prediction restarts from the measurement this often."""
ACTUATION_DELAYS_S = (0.002, 0.003, 0.004)
"""Candidate lags of a frame's duty reaching the motors after its IMU sample (a period
until the loop runs, then the loop's computing)."""
GYRO_DELAYS_S = (0.0, 0.001)
"""Candidate ages of the gyro sample beyond its low-pass (the burst read at the loop's start)."""
MIN_WINDOWS = 150
"""Fewer usable windows than this: not enough excitation."""
MAX_RELATIVE_STD = 0.15
"""A21 or b2 less certain than this (std / value): the fit is not trusted."""
_TRIM_SIGMAS = 4.0
_TRIM_ROUNDS = 3
_SMOOTH_KF_S = 2.0
_TERMS = ("a21", "b2", "b2_coulomb", "phi_per_x_dot", "offset")


@dataclass(frozen=True, slots=True, eq=False)
class Prediction:
    """The validation's held-out pitch rate: measured and the model's (rad/s), on t_s."""

    t_s: FloatArray
    measured_rad_s: FloatArray
    predicted_rad_s: FloatArray


@dataclass(frozen=True, slots=True)
class PlantFit:
    """The identified plant; every ``*_std`` is one standard deviation.

    ``a21`` (1/s^2) and ``b2`` (rad/s^2 per N at the wheels) are the reduced wheeled
    model's, ``b2_commanded`` the loop's: per N of commanded ``u``; ``coulomb_n`` the
    drive's Coulomb friction as a force at the wheels (both motors: the file's value plus
    what its compensation left over), ``coulomb_motor_n_m`` the same at one motor's shaft;
    ``phi_per_x_dot`` the viscous coupling ``A[phi_dot, x_dot]`` of the full model
    (rad/s^2 per m/s);
    ``drive_gain`` the force that arrived per N of commanded ``u`` (1 for a drive whose
    model matches the motors). ``file_a21``/``file_b2`` are the robot file's own model.
    """

    a21: float
    a21_std: float
    b2: float
    b2_std: float
    b2_commanded: float
    b2_commanded_std: float
    coulomb_n: float
    coulomb_n_std: float
    coulomb_motor_n_m: float
    phi_per_x_dot: float
    phi_per_x_dot_std: float
    drive_gain: float
    actuation_delay_s: float
    gyro_delay_s: float
    windows_used: int
    windows_total: int
    residual_rms_rad_s: float
    validation_r2: float
    validation_rms_rad_s: float
    validation_windows: int
    prediction_rms_rad_s: float
    duration_s: float
    excitation: str
    robot_name: str
    file_a21: float
    file_b2: float
    prediction: Prediction | None = field(default=None, compare=False, repr=False)

    def as_dict(self) -> dict[str, float | int | str]:
        """The numbers, for ``--json`` (the prediction's series left out)."""
        return {k: getattr(self, k) for k in self.__dataclass_fields__ if k != "prediction"}

    def lines(self) -> list[str]:
        """The fit as short human-readable lines."""
        a_err = (self.a21 / self.file_a21 - 1.0) * 100.0
        b_err = (self.b2 / self.file_b2 - 1.0) * 100.0
        return [
            f"robot {self.robot_name}: {self.duration_s:.1f} s armed, "
            f"excitation {self.excitation}, {self.windows_used} of {self.windows_total} "
            f"windows used, duty applied {self.actuation_delay_s * 1e3:.0f} ms late, "
            f"gyro {self.gyro_delay_s * 1e3:.0f} ms late (and low-passed)",
            f"a21 = {self.a21:.3f} +- {self.a21_std:.3f} 1/s^2 "
            f"(the file's model: {self.file_a21:.3f}, {a_err:+.1f} %)",
            f"b2  = {self.b2:.4f} +- {self.b2_std:.4f} rad/s^2 per N "
            f"(the file's model: {self.file_b2:.4f}, {b_err:+.1f} %)",
            f"Coulomb friction {self.coulomb_n:.3f} +- {self.coulomb_n_std:.3f} N at the "
            f"wheels ({self.coulomb_motor_n_m:.5f} N m at each motor)",
            f"viscous coupling phi''/x_dot {self.phi_per_x_dot:+.3f} +- "
            f"{self.phi_per_x_dot_std:.3f} rad/s^2 per m/s",
            f"drive: {self.drive_gain:.3f} N at the wheels per N of commanded u, so "
            f"{self.b2_commanded:.4f} +- {self.b2_commanded_std:.4f} rad/s^2 per N of u",
            f"validation on held-out data: R^2 {self.validation_r2:.3f} over "
            f"{self.validation_windows} windows, rate error {self.validation_rms_rad_s:.4f} "
            f"rad/s per window; {PREDICT_HORIZON_S:g} s predictions "
            f"{self.prediction_rms_rad_s:.4f} rad/s RMS",
        ]


def _integral(v: FloatArray, dt: FloatArray) -> FloatArray:
    return np.concatenate([[0.0], np.cumsum(0.5 * (v[1:] + v[:-1]) * dt)])


def _wheel_speed(angle_rad: FloatArray, t_s: FloatArray) -> FloatArray:
    # Centred differences over +-2 frames: no lag, and 1 count of 1496 a tick smoothed.
    out = np.zeros_like(angle_rad)
    out[2:-2] = (angle_rad[4:] - angle_rad[:-4]) / (t_s[4:] - t_s[:-4])
    out[:2], out[-2:] = out[2], out[-3]
    return out


@dataclass(frozen=True, slots=True, eq=False)
class _Series:
    t: FloatArray
    dt: FloatArray
    rate: FloatArray
    phi: FloatArray
    duties: tuple[FloatArray, FloatArray]
    omegas: tuple[FloatArray, FloatArray]
    v_motor: FloatArray
    volts_to_n: float
    emf_v_per_rad_s: float
    viscous_n_per_rad_s: float
    omega: FloatArray
    x_dot: FloatArray
    u: FloatArray

    def force(self, actuation_s: float) -> FloatArray:
        """The motors' force at the wheels (N) with the duties applied ``actuation_s`` late.

        The back-EMF follows the wheels' speed now; the duty of a frame reaches the
        motors after the loop has computed it.
        """
        total = np.zeros_like(self.t)
        for duty, omega in zip(self.duties, self.omegas, strict=True):
            applied = np.interp(self.t - actuation_s, self.t, duty)
            driven = self.volts_to_n * (applied * self.v_motor - self.emf_v_per_rad_s * omega)
            total += np.where(applied != 0.0, driven, 0.0) - self.viscous_n_per_rad_s * omega
        return total


def _series(session: ArmedTelemetry) -> _Series:
    robot = session.robot
    motor, r = robot.motor, robot.base.wheel_radius_m
    t = session.t_s
    dt = np.diff(t)
    rate = session.gyro_rate_rad_s
    phi_gyro = _integral(rate, dt)
    n_smooth = max(1, round(_SMOOTH_KF_S / float(np.median(dt))))
    offset = np.convolve(session.kf_angle_rad - phi_gyro, np.ones(n_smooth) / n_smooth, "same")
    edge = min(n_smooth // 2, offset.size - 1)
    offset[:edge] = offset[edge]
    offset[-edge:] = offset[-edge - 1]
    g, kt, eta = motor.gear_ratio, motor.torque_constant_n_m_per_a, motor.gear_efficiency
    # A frame is stamped with its IMU sample's time; the loop reads the encoders when it
    # takes that sample, a period later: on the frame's clock the wheels are that late.
    period = float(np.median(dt))
    omegas = tuple(
        np.interp(t - period, t, _wheel_speed(angle, t))
        for angle in (session.wheel_left_rad, session.wheel_right_rad)
    )
    omega = 0.5 * (omegas[0] + omegas[1])
    return _Series(
        t=t,
        dt=dt,
        rate=rate,
        phi=phi_gyro + offset,
        duties=(session.duty_left, session.duty_right),
        omegas=(omegas[0], omegas[1]),
        v_motor=session.batt_v - robot.driver.drop_v,
        volts_to_n=eta * g * kt / (r * motor.resistance_ohm),
        emf_v_per_rad_s=g * kt,
        viscous_n_per_rad_s=eta * g * g * motor.viscous_friction_n_m_s_per_rad / r,
        omega=omega,
        x_dot=r * (omega - rate),
        u=session.u_n,
    )


def _gyro_lowpass(v: FloatArray, dt_s: float) -> FloatArray:
    alpha = 1.0 - math.exp(-2.0 * math.pi * GYRO_DLPF_HZ * dt_s)
    return np.asarray(lfilter([alpha], [1.0, alpha - 1.0], v), dtype=np.float64)


@dataclass(frozen=True, slots=True, eq=False)
class _Windows:
    A: FloatArray
    y: FloatArray
    usable: BoolArray
    block: npt.NDArray[np.int64]
    start: npt.NDArray[np.int64]


def _inputs(s: _Series, delays: tuple[float, float]) -> list[FloatArray]:
    """u, friction sign and x_dot as the gyro sees their effect: delayed and low-passed."""
    actuation_s, gyro_s = delays
    dt_med = float(np.median(s.dt))
    raw = (np.interp(s.t - actuation_s, s.t, s.u), np.sign(s.omega), s.x_dot)
    return [_gyro_lowpass(np.interp(s.t - gyro_s, s.t, v), dt_med) for v in raw]


def _windows(s: _Series, delays: tuple[float, float]) -> _Windows:
    dt_med = float(np.median(s.dt))
    filtered = _inputs(s, delays)
    cols = [_integral(s.phi, s.dt), *(_integral(v, s.dt) for v in filtered), s.t]
    n = WINDOW_SAMPLES
    lead = 5  # the low-pass's memory before the window
    start = np.arange(lead, s.t.size - n - 1, n)
    A = np.column_stack([c[start + n] - c[start] for c in cols])
    y = s.rate[start + n] - s.rate[start]
    omega_delayed = np.abs(np.interp(s.t - delays[1], s.t, s.omega))
    slowest = np.array([omega_delayed[i - lead : i + n + 1].min() for i in start])
    gaps = np.array([np.diff(s.t[i : i + n + 1]).max() for i in start])
    usable = (slowest > MIN_WHEEL_RAD_S) & (gaps < 1.5 * dt_med)
    block = ((s.t[start] - s.t[0]) // BLOCK_S).astype(np.int64)
    return _Windows(A=A, y=y, usable=usable, block=block, start=start)


def _robust_lstsq(A: FloatArray, y: FloatArray, usable: BoolArray) -> tuple[FloatArray, BoolArray]:
    keep = usable.copy()
    theta = np.zeros(A.shape[1])
    for _ in range(_TRIM_ROUNDS):
        if keep.sum() <= A.shape[1]:
            break
        theta = np.asarray(np.linalg.lstsq(A[keep], y[keep], rcond=None)[0], dtype=np.float64)
        residual = y - A @ theta
        scale = 1.4826 * float(np.median(np.abs(residual[keep])))
        keep = usable & (np.abs(residual) < _TRIM_SIGMAS * max(scale, 1e-12))
    return theta, keep


def _std(A: FloatArray, y: FloatArray, theta: FloatArray, keep: BoolArray) -> FloatArray:
    residual = y[keep] - A[keep] @ theta
    dof = max(int(keep.sum()) - A.shape[1], 1)
    sigma2 = float(residual @ residual) / dof
    cov = sigma2 * np.linalg.pinv(A[keep].T @ A[keep])
    return np.asarray(np.sqrt(np.clip(np.diag(cov), 0.0, None)), dtype=np.float64)


def _jackknife(w: _Windows, fit_mask: BoolArray) -> FloatArray:
    blocks = np.unique(w.block[fit_mask])
    if blocks.size < 3:
        return np.full(w.A.shape[1], np.inf)
    estimates = []
    for b in blocks:
        theta, _ = _robust_lstsq(w.A, w.y, fit_mask & (w.block != b))
        estimates.append(theta)
    e = np.array(estimates)
    k = blocks.size
    return np.asarray(np.sqrt((k - 1) / k * np.sum((e - e.mean(axis=0)) ** 2, axis=0)))


def _prediction(
    s: _Series, w: _Windows, theta: FloatArray, held: BoolArray, delays: tuple[float, float]
) -> Prediction:
    """The held-out pitch rate predicted open loop, restarted from the measurement."""
    inputs = _inputs(s, delays)
    accel = theta[0] * s.phi + sum(th * v for th, v in zip(theta[1:4], inputs, strict=True))
    accel = accel + theta[4]
    held_samples = np.zeros(s.t.size, dtype=bool)
    for i in w.start[held]:
        held_samples[i : i + WINDOW_SAMPLES] = True
    predicted = np.full(s.t.size, np.nan)
    restart = 0
    for i in range(s.t.size):
        if not held_samples[i]:
            restart = -1
            continue
        if restart < 0 or s.t[i] - s.t[restart] >= PREDICT_HORIZON_S:
            restart = i
            predicted[i] = s.rate[i]
        else:
            predicted[i] = predicted[i - 1] + 0.5 * (accel[i] + accel[i - 1]) * s.dt[i - 1]
    picked = held_samples & np.isfinite(predicted)
    return Prediction(s.t[picked] - s.t[0], s.rate[picked], predicted[picked])


def fit_plant(session: ArmedTelemetry) -> PlantFit:
    """Identify ``a21``, ``b2`` and the friction from a recording's armed telemetry.

    Raises
    ------
    IdentifyError
        Too few wheel-turning windows, or ``a21``/``b2`` not determined to
        :data:`MAX_RELATIVE_STD` (not enough excitation), or not physical (<= 0).

    """
    s = _series(session)
    best: tuple[float, tuple[float, float], _Windows, FloatArray, BoolArray, BoolArray] | None = (
        None
    )
    for delay in itertools.product(ACTUATION_DELAYS_S, GYRO_DELAYS_S):
        w = _windows(s, delay)
        held = (w.block % HOLDOUT_EVERY) == HOLDOUT_EVERY - 1
        fit_mask = w.usable & ~held
        if fit_mask.sum() < MIN_WINDOWS:
            continue
        theta, keep = _robust_lstsq(w.A, w.y, fit_mask)
        residual = w.y[keep] - w.A[keep] @ theta
        rms = float(np.sqrt(np.mean(residual**2)))
        if best is None or rms < best[0]:
            best = (rms, delay, w, theta, keep, held)
    first = _windows(s, (0.0, 0.0))
    total = int(first.usable.size)
    if best is None:
        used = int(first.usable.sum())
        raise IdentifyError(
            f"only {used} of {total} windows have the wheels turning (needs "
            f"{MIN_WINDOWS} outside the held-out blocks): not enough excitation to "
            "identify the plant; record an identification run"
        )
    rms, delay, w, theta, keep, held = best
    std = np.maximum(_std(w.A, w.y, theta, keep), _jackknife(w, w.usable & ~held))
    turning = np.abs(s.omega) > MIN_WHEEL_RAD_S
    drive_gain = float(np.linalg.lstsq(
        np.column_stack([s.u[turning], np.sign(s.omega[turning])]),
        s.force(delay[0])[turning],
        rcond=None,
    )[0][0])  # fmt: skip
    if not drive_gain > 0.0:
        raise IdentifyError(
            f"the motors' force does not follow the commanded u (gain {drive_gain:.3g}): "
            "check the wiring and the file's motor constants before identifying"
        )
    a21, b2_commanded = float(theta[0]), float(theta[1])
    b2 = b2_commanded / drive_gain
    std = std.copy()
    std_b2_commanded = float(std[1])
    std[1] = std_b2_commanded / drive_gain
    if not (a21 > 0.0 and b2 > 0.0):
        raise IdentifyError(
            f"the fit gives a21 = {a21:.3g}, b2 = {b2:.3g} (both must be > 0): the recording "
            "does not excite the plant enough to identify it"
        )
    for name, value, sd in (("a21", a21, std[0]), ("b2", b2, std[1])):
        if not sd <= MAX_RELATIVE_STD * value:
            raise IdentifyError(
                f"{name} = {value:.3g} +- {sd:.2g} is uncertain by more than "
                f"{MAX_RELATIVE_STD:.0%} (the recording moves too little, or its {BLOCK_S:g} s "
                "blocks disagree): the fit cannot be trusted; record an identification run"
            )
    # Held-out windows: predicted against measured change of the pitch rate.
    check = w.usable & held
    trimmed = check & (np.abs(w.y - w.A @ theta) < _TRIM_SIGMAS * 1.4826 * np.median(
        np.abs((w.y - w.A @ theta)[keep])))  # fmt: skip
    y_held = w.y[trimmed]
    err = y_held - w.A[trimmed] @ theta
    r2 = (
        1.0 - float(err @ err) / float(np.sum((y_held - y_held.mean()) ** 2))
        if y_held.size > 1
        else math.nan
    )
    prediction = _prediction(s, w, theta, trimmed, delay)
    pred_rms = float(
        np.sqrt(np.mean((prediction.measured_rad_s - prediction.predicted_rad_s) ** 2))
    )
    # What the drive's friction compensation left over, as a force at the wheels.
    leftover = -float(theta[2]) / b2
    leftover_std = float(std[2]) / b2
    robot = session.robot
    motor = robot.motor
    per_motor = robot.base.wheel_radius_m / (2.0 * motor.gear_efficiency * motor.gear_ratio)
    file_coulomb_n = motor.coulomb_friction_n_m / per_motor
    file_model = wheeled_model(robot, 2)
    return PlantFit(
        a21=a21,
        a21_std=float(std[0]),
        b2=b2,
        b2_std=float(std[1]),
        b2_commanded=b2_commanded,
        b2_commanded_std=std_b2_commanded,
        coulomb_n=file_coulomb_n + leftover,
        coulomb_n_std=leftover_std,
        coulomb_motor_n_m=(file_coulomb_n + leftover) * per_motor,
        phi_per_x_dot=float(theta[3]),
        phi_per_x_dot_std=float(std[3]),
        drive_gain=drive_gain,
        actuation_delay_s=delay[0],
        gyro_delay_s=delay[1],
        windows_used=int(keep.sum()),
        windows_total=total,
        residual_rms_rad_s=rms,
        validation_r2=r2,
        validation_rms_rad_s=float(np.sqrt(np.mean(err**2))) if err.size else math.nan,
        validation_windows=int(trimmed.sum()),
        prediction_rms_rad_s=pred_rms,
        duration_s=session.duration_s,
        excitation=session.excitation,
        robot_name=robot.name,
        file_a21=float(file_model.A[1, 0]),
        file_b2=float(file_model.B[1, 0]),
        prediction=prediction,
    )
