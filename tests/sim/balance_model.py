"""An independent model of the balance loop, to check the simulated robot and the issue's numbers.

Written from the paper and the hardware contract, not from the harness's C:
the cart-pendulum of eqs. (3)/(6) (theta = pi + phi, Table 1, b = 0.1), the
MPU6050 8 cm above the axle measuring specific force in chip axes
(ax = x'' cos phi + g sin phi - h phi'', az = g cos phi - x'' sin phi - h phi'^2;
gyro rate = phi'), the chip's DLPF (first order, 44/42 Hz), the sample one
period old when used (read at the tick, used at the next), the angle+bias
filter of ``firmware/core/kalman.c`` (P += Q dt), the firmware's optional
compensation of the chip's own acceleration (``firmware/core/accel_comp.c``:
the encoder sum's second difference, the rim's acceleration, less (r + l_imu)
phi'' from the gyro's difference, low-passed by four stages of alpha 1/4 in
cascade), u = -K x and
the motor update ~0.9 ms after the tick.

``loop_rate`` linearises one 2 ms period exactly (the dynamics are linear in
the state: one column per unit vector) and returns the fastest closed-loop
eigenvalue in 1/s; ``simulate`` runs the nonlinear plant (RK4, 1 kHz) with
datasheet noise, a 1.5 deg/s gyro bias and the firmware's quantisation.
``accel_sign`` = -1 flips the cart-acceleration term of the accelerometer
(acc angle = phi - x''/g): the sign error that reproduces the issue's
"R = 1: 0.55 deg RMS, push in 0.5 s; R = 0.03: never settles".
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

BIG_M = SMALL_M = 0.285
L_C, G, I_C, B_FRIC = 0.0565, 9.8, 0.003639165, 0.1
ML, MT, JJ = SMALL_M * L_C, BIG_M + SMALL_M, I_C + SMALL_M * L_C**2
DET0 = MT * JJ - ML * ML
DEG = 180.0 / math.pi
K_PAPER = (29.6942, 4.1158)
WHEEL_R, CPR = 0.0325, 1496
DT, WORK_S = 0.002, 0.0009
W_ACC, W_GYR = 2 * math.pi * 44, 2 * math.pi * 42
COMP_ALPHA, COMP_STAGES = 1.0 / 4.0, 4
COMP_L_IMU = 0.08  # the firmware's compile-time chip height (ACCOMP_L_IMU_M)


def kalman_gain(r: float, q_angle: float = 0.001, q_bias: float = 0.003) -> tuple[float, float]:
    """Steady-state gain of the firmware's filter (its covariance recursion at 500 Hz)."""
    p00 = p01 = p11 = 0.0
    k0 = k1 = 0.0
    for _ in range(40_000):
        p00 += DT * (DT * p11 - 2 * p01 + q_angle)
        p01 -= DT * p11
        p11 += q_bias * DT
        s = p00 + r
        k0, k1 = p00 / s, p01 / s
        p00, p01, p11 = p00 * (1 - k0), p01 * (1 - k0), p11 - k1 * p01
    return k0, k1


def _lin_accel(z: np.ndarray, force: np.ndarray, vnl: float) -> tuple[np.ndarray, np.ndarray]:
    xd, phi, phid = z[1], z[2], z[3]
    if vnl > 0:  # DC motor: stall force u_max, back-EMF on the rim speed
        force = force - 10.0 / vnl * (xd + WHEEL_R * phid)
    r1 = force - B_FRIC * xd
    r2 = ML * G * phi
    return (r1 * JJ + ML * r2) / DET0, (MT * r2 + ML * r1) / DET0


def loop_rate(
    kf_r: float = 1.0,
    *,
    accel_sign: float = 1.0,
    compensate: bool = False,
    vnl: float = 0.0,
    h: float = 0.08,
) -> complex:
    """Fastest eigenvalue (1/s) of the linearised loop; z = plant 4, DLPF 2, sample 2, kf 2, u,
    encoder position, encoder velocity, the compensation's 4 stages, the previous gyro sample."""
    k0, k1 = kalman_gain(kf_r)
    n = 18
    z = np.eye(n)

    def deriv(p: np.ndarray, u: np.ndarray) -> np.ndarray:
        xdd, pdd = _lin_accel(p, u, vnl)
        acc = (accel_sign * xdd + G * p[2] - h * pdd) / G * DEG
        return np.vstack([p[1], xdd, p[3], pdd, W_ACC * (acc - p[4]), W_GYR * (p[3] * DEG - p[5])])

    def integrate(p: np.ndarray, u: np.ndarray, t: float, steps: int) -> np.ndarray:
        hh = t / steps
        for _ in range(steps):
            a = deriv(p, u)
            b = deriv(p + hh / 2 * a, u)
            c = deriv(p + hh / 2 * b, u)
            d = deriv(p + hh * c, u)
            p = p + hh / 6 * (a + 2 * b + 2 * c + d)
        return p

    p6 = z[:6].copy()
    sa, sg, ang, bias, u_old = z[6].copy(), z[7], z[8], z[9], z[10]
    xw_prev, v_prev, sg_prev = z[11], z[12], z[17]
    xw = p6[0] + WHEEL_R * p6[2]  # the encoders follow the wheel relative to the body
    v = (xw - xw_prev) / DT
    # the chip's acceleration: the rim's less (r + l_imu) phi'' (the gyro's difference)
    stage = (v - v_prev) / DT - (WHEEL_R + COMP_L_IMU) * (sg - sg_prev) / DT / DEG
    stages = []
    for i in range(COMP_STAGES):
        stage = z[13 + i] + COMP_ALPHA * (stage - z[13 + i])
        stages.append(stage)
    if compensate:
        sa = sa - stage / G * DEG
    pred = ang + DT * (sg - bias)
    innov = sa - pred
    ang = pred + k0 * innov
    bias = bias + k1 * innov
    u_new = -(K_PAPER[0] * ang + K_PAPER[1] * (sg - bias)) / DEG
    new_sa, new_sg = p6[4].copy(), p6[5].copy()
    p6 = integrate(p6, u_old, WORK_S, 4)
    p6 = integrate(p6, u_new, DT - WORK_S, 6)
    step = np.vstack([p6, new_sa, new_sg, ang, bias, u_new, xw, v, *stages, sg])
    ev = np.linalg.eigvals(step).astype(complex)
    ev = ev[np.abs(ev) > 1e-9]
    s = np.log(ev) / DT
    return complex(s[np.argmax(s.real)])


@dataclass
class Run:
    """One nonlinear run: series at the loop rate (degrees, metres, seconds)."""

    t: np.ndarray
    phi_deg: np.ndarray
    kf_deg: np.ndarray
    acc_deg: np.ndarray
    x_m: np.ndarray
    released_t_s: float
    push_t_s: float | None = None
    extra: dict[str, float] = field(default_factory=dict)

    def kf_rms_deg(self, t0: float, t1: float) -> float:
        sel = (self.t > t0) & (self.t < t1)
        return float(np.sqrt(np.mean((self.kf_deg[sel] - self.phi_deg[sel]) ** 2)))

    def recovery_s(self) -> float:
        """Time after the push until |phi| < 1 deg for good (inf: not within the run)."""
        assert self.push_t_s is not None
        bad = (self.t > self.push_t_s) & (np.abs(self.phi_deg) >= 1.0)
        if not bad.any():
            return 0.0
        last = float(self.t[bad][-1])
        return math.inf if last > self.t[-1] - 0.1 else last - self.push_t_s


def _accel(s: np.ndarray, force: float) -> tuple[float, float]:
    _, xd, phi, phid = s
    sn, cs = math.sin(phi), math.cos(phi)
    r1 = force - B_FRIC * xd - ML * phid * phid * sn
    r2 = ML * G * sn
    det = MT * JJ - ML * ML * cs * cs
    return (r1 * JJ + ML * cs * r2) / det, (MT * r2 + ML * cs * r1) / det


def _rk4(s: np.ndarray, force: float, h: float) -> np.ndarray:
    def f(q: np.ndarray) -> np.ndarray:
        xdd, pdd = _accel(q, force)
        return np.array([q[1], xdd, q[3], pdd])

    a = f(s)
    b = f(s + h / 2 * a)
    c = f(s + h / 2 * b)
    d = f(s + h * c)
    return s + h / 6 * (a + 2 * b + 2 * c + d)


def simulate(  # noqa: PLR0912
    kf_r: float = 1.0,
    *,
    t_end_s: float = 8.0,
    push: tuple[float, float] | None = None,
    accel_sign: float = 1.0,
    compensate: bool = False,
    seed: int = 3,
    tilt_deg: float = 5.0,
    h: float = 0.08,
) -> Run:
    """Held at tilt_deg for the 1 s calibration, armed, released; push = (s, rad/s) after it."""
    rng = np.random.default_rng(seed)
    hp = 0.001
    sig_a = 400e-6 * math.sqrt(0.5 / hp)
    sig_g = 0.005 * math.sqrt(0.5 / hp)
    aa, ag = 1 - math.exp(-W_ACC * hp), 1 - math.exp(-W_GYR * hp)
    s = np.array([0.0, 0.0, math.radians(tilt_deg), 0.0])
    lp: np.ndarray | None = None
    sample: tuple[int, int, int] | None = None
    held, armed = True, False
    u_applied = 0.0
    ang = bias = p00 = p01 = p11 = 0.0
    calib: list[tuple[float, float]] = []
    enc_prev: int | None = None
    dsum_prev, gy_prev, primed = 0, 0, 0
    stages = [0.0] * COMP_STAGES
    m_per_count = math.pi * WHEEL_R / CPR  # of the sum of both wheels' counts
    out: dict[str, list[float]] = {k: [] for k in ("t", "phi", "kf", "acc", "x")}
    released = push_t = None
    for k in range(int(t_end_s / DT)):
        t = k * DT
        u_new = 0.0
        if sample is not None:
            ax, az, gy = sample
            gyro = -gy / 131.0
            enc = 2 * math.floor((s[0] / WHEEL_R + s[2]) / (2 * math.pi) * CPR)
            dsum = enc - (enc_prev if enc_prev is not None else 0)
            enc_prev = enc
            dgy, gy_prev = gy - gy_prev, gy
            if primed < 2:
                dsum_prev, primed = dsum, primed + 1
            else:
                d2 = max(-64, min(64, dsum - dsum_prev))
                dsum_prev = dsum
                # the chip's acceleration (m/s^2): the rim's less (r + l_imu) phi''
                chip = m_per_count * d2 / DT**2 + (WHEEL_R + COMP_L_IMU) * dgy / 131.0 / DT / DEG
                for i in range(COMP_STAGES):
                    chip = stages[i] = stages[i] + COMP_ALPHA * (chip - stages[i])
            comp_deg = stages[-1] / G * DEG if compensate and primed >= 2 else 0.0
            # taken off the angle, linearly, as robot.c does (accel_comp.h says why)
            acc = math.degrees(math.atan2(ax, az)) - comp_deg
            if not armed:
                calib.append((acc, gyro))
                if len(calib) == 500:
                    ang = float(np.mean([c[0] for c in calib]))
                    bias = float(np.mean([c[1] for c in calib]))
                    armed = True
            else:
                ang += DT * (gyro - bias)
                p00 += DT * (DT * p11 - 2 * p01 + 0.001)
                p01 -= DT * p11
                p11 += 0.003 * DT
                k0, k1 = p00 / (p00 + kf_r), p01 / (p00 + kf_r)
                innov = acc - ang
                ang += k0 * innov
                bias += k1 * innov
                p00, p01, p11 = p00 * (1 - k0), p01 * (1 - k0), p11 - k1 * p01
                u = -(K_PAPER[0] * ang + K_PAPER[1] * (gyro - bias)) / DEG
                u_sat = max(-10.0, min(10.0, u))
                duty = min(255, int(abs(u_sat) / 10.0 * 255 + 0.5))
                u_new = math.copysign(duty / 255 * 10.0, u_sat)
                if held and duty:
                    held, released = False, t
            out["t"].append(t)
            out["phi"].append(math.degrees(s[2]))
            out["kf"].append(ang if armed else math.nan)
            out["acc"].append(acc)
            out["x"].append(s[0])
        if push and released is not None and push_t is None and t >= released + push[0]:
            s[3] += push[1]
            push_t = t
        for sub in range(2):  # the chip samples at 1 kHz; the read at the tick takes a snapshot
            xdd, pdd = (0.0, 0.0) if held else _accel(s, u_applied)
            sn, cs, w2 = math.sin(s[2]), math.cos(s[2]), s[3] ** 2
            fx = (accel_sign * xdd * cs + G * sn - h * pdd) / G
            fz = (G * cs - accel_sign * xdd * sn - h * w2) / G
            raw = np.array(
                [
                    fx + sig_a * rng.standard_normal(),
                    fz + sig_a * rng.standard_normal(),
                    -math.degrees(s[3]) + 1.5 + sig_g * rng.standard_normal(),
                ]
            )
            if lp is None:
                lp = raw.copy()
            lp += np.array([aa, aa, ag]) * (raw - lp)
            if sub == 0:
                sample = (round(lp[0] * 16384), round(lp[1] * 16384), round(lp[2] * 131))
                if not held:
                    s = _rk4(s, u_applied, WORK_S)
                u_applied = u_new
                if not held:
                    s = _rk4(s, u_applied, hp - WORK_S)
            elif not held:
                s = _rk4(s, u_applied, hp)
            if abs(s[2]) > math.radians(80):  # on the floor
                s[2], s[3] = math.copysign(math.radians(80), s[2]), 0.0
    assert released is not None
    return Run(
        np.array(out["t"]),
        np.array(out["phi"]),
        np.array(out["kf"]),
        np.array(out["acc"]),
        np.array(out["x"]),
        released,
        push_t,
    )
