/*
 * accel_comp.h - remove the chip's own acceleration from the accelerometer.
 *
 * The MPU6050 measures specific force, so the acceleration of the chip itself
 * enters ax: ax = x'' cos(phi) + g sin(phi) - l_imu phi'' (hardware contract
 * axes; l_imu = the chip's height above the axle). A steady accelerating lean
 * (x'' = -g tan phi, phi'' = 0) then reads ax = 0, "upright", and the gyro
 * reads "still": neither sensor sees it, and the angle + bias filter follows
 * it. With the paper's 2-state LQR this is an unstable closed-loop mode
 * (+0.70 /s with R = 1, +1.19 /s with R = 0.03 on the eq. (3)/(6) plant with
 * the chip 8 cm above the axle, 500 Hz). The wheel encoders do see it: their
 * second difference is the rim's acceleration x'' + r phi'' (the count follows
 * the wheel angle relative to the body), and the gyro's first difference is
 * phi''. Together they give the chip's acceleration,
 *     x'' - l_imu phi'' = (x'' + r phi'') - (r + l_imu) phi'',
 * which this module low-passes and returns as an angle (degrees) that
 * robot.c takes off atan2(ax, az), leaving the tilt. Assumes rolling without
 * slip.
 *
 * The low-pass is the point. One count of the encoder sum's second
 * difference is 17 m/s^2 at 500 Hz and 1496 cpr (100 deg of "tilt"), and a
 * robot balancing still sits on count edges: the sum steps 0, 2, 0, -2 across
 * an edge, a train of +-2 count spikes while the true x'' is 0.03 m/s^2 RMS.
 * The first-order filter used before (alpha 1/16, 30 ms) passes much of the
 * spikes (a double differentiator over one pole still rises with frequency):
 * on the real ELF in the simulator (seed 3, the paper's gains, 30 s without
 * pushes) acc_angle_deg was 5.44 deg RMS off the true tilt, 12.8 deg peak, a
 * sawtooth, while the uncompensated atan2 is only 0.20 deg RMS off. Of the
 * 5.44, the count quantisation through the filter was 5.44: the same filter
 * on the true x'' + r phi'' gives 0.07, the tangential term is 0.03 and the
 * chip's noise 0.19. ACCOMP_STAGES first-order stages in cascade, each alpha =
 * 2^-ACCOMP_SHIFT (four of 1/4: 24 ms of delay at low frequency, less than
 * before, but falling as f^-4 above 40 Hz) leave 0.51 deg RMS, 2.6 deg peak.
 * Measured on the same run (deg RMS, delay): two of 1/16 0.30, 60 ms; 1/8,
 * 1/8, 1/4 0.34, 34 ms; three of 1/4 1.09, 18 ms; a 16-step window's second
 * difference then alpha 1/16 0.20, 62 ms. Slower is quieter, but the delay is
 * what a push costs: its braking (up to 17 m/s^2) is seen late (with 60 ms
 * the stiff position hold recovered from a push in 0.90 s instead of 0.52).
 *
 * The gyro term is the chip's tangential acceleration: 0.03 deg RMS while
 * balancing still, but catching a push (phi'' of tens of rad/s^2) it halves
 * the accelerometer's error in the 0.5 s after a 1 rad/s push (paper's gains:
 * 3.4 instead of 6.4 deg RMS, the Kalman angle 0.9 instead of 1.2 deg off at
 * most, recovered in 0.145 instead of 0.162 s; the stiff position hold's
 * error halves too, but it recovered in 0.60 s instead of 0.52, its lean to
 * return dominating). Differencing removes the
 * gyro's bias; its noise is ~1/100 of the encoders' quantisation. l_imu is a
 * compile-time constant (ACCOMP_L_IMU_M, the robot file's imu_height_m) until
 * a parameter carries it. Without encoders (the fallback) only the gyro term
 * remains, and it takes off (r + l_imu) phi'' where the chip senses l_imu phi''.
 *
 * The result comes off the angle linearly (phi_acc = atan2(ax, az) - the
 * angle returned here), not off ax inside the atan2: atan2(ax, az) =
 * phi + atan(a / g) for a chip accelerating at a, so the subtraction is exact
 * to (a/g)^3 / 3 (0.16 deg at 2 m/s^2). (Inside it, the old filter's spikes,
 * bent by the atan2's curvature, left +1.5 deg of tilt per m/s, which
 * cancelled most of the position loop's speed feedback.)
 *
 * Integer arithmetic per step (flash and cycles are short on the AVR), in
 * units of 2^-ACCOMP_FRAC_BITS degree, the stages' roundings alternating so
 * that they leave no mean (< 0.0006 deg at any rolling speed); one int32 ->
 * float conversion and an exponent shift at the end; floats only in the
 * scale. Cost: ~30 cycles more per iteration than the first-order filter
 * with its float multiply in robot.c (robot_step 12,958 vs 12,928 cycles).
 */
#ifndef ACCEL_COMP_H
#define ACCEL_COMP_H

#include <stdint.h>

#include "fastmath.h"

#define ACCOMP_STAGES 4       /* first-order stages in cascade */
#define ACCOMP_SHIFT 2        /* each stage's alpha = 2^-ACCOMP_SHIFT per step */
#define ACCOMP_FRAC_BITS FM_ANGLE_FRAC_BITS /* the filter's unit: 2^-12 deg, fm_atan2_fixed's */
#define ACCOMP_L_IMU_M 0.08f  /* the MPU6050's height above the axle (m): compile-time, see above */
#define ACCOMP_D2_MAX 64      /* |second difference| clamp, counts/step^2 (far beyond physics) */
/* Scale clamps: an input is at most 64 counts x 2^21 + 2^15 LSB (the gyro's wrapped
 * difference) x 2^14 < 2^30, so no stage's v - y overflows int32 whatever the parameters
 * (500 Hz, 1496 cpr, 32.5 mm: 408,323 and 179). */
#define ACCOMP_PER_D2_MAX 2097152L
#define ACCOMP_PER_DGY_MAX 16384
#define ACCOMP_GYRO_LSB_PER_DPS 131.0f /* GYRO_CONFIG FS_SEL = 0 */
#define ACCOMP_G_MPS2 9.80665f

typedef struct {
    int32_t sum_prev;   /* encoder sum at the previous step */
    int32_t dsum_prev;  /* its change over the previous step */
    int16_t gy_prev;    /* gyro Y at the previous step, raw */
    uint8_t primed;     /* steps seen since the reset, up to 2 */
    int32_t per_d2;     /* filter units per (encoder count per step^2) */
    int16_t per_dgy;    /* filter units per (gyro LSB per step) */
    int32_t y[ACCOMP_STAGES]; /* the stages' outputs, 2^-ACCOMP_FRAC_BITS deg */
} accomp_t;

/* Forget the history (the next two steps only prime it); keeps the scale. */
void accomp_reset(accomp_t *c);

/*
 * Scale: metres of rim travel per count of the encoder sum (pi r / cpr), the
 * step rate 1/dt (1/s) and the wheel radius r (m).
 */
void accomp_set_scale(accomp_t *c, float m_per_count, float inv_dt, float wheel_radius_m);

/*
 * One step: the encoder sum (left + right) and the raw gyro Y (chip axes:
 * gy = -phi_dot) now; returns the low-passed chip acceleration as an angle
 * in 2^-ACCOMP_FRAC_BITS degree (|.| < 2^30), to take off
 * fm_atan2_fixed(ax, az) before the one conversion to float; 0 while
 * priming. Call once per control period.
 */
int32_t accomp_step_fixed(accomp_t *c, int32_t enc_sum, int16_t gy);

/* The same step, the angle in degrees (a float). */
float accomp_step(accomp_t *c, int32_t enc_sum, int16_t gy);

#endif
