/*
 * kalman.h - angle + gyro-bias Kalman filter (degrees, deg/s).
 *
 * The filter of the paper (section III.B): state x = [angle_deg, bias_dps],
 * predicted with the gyro rate and corrected with the accelerometer angle.
 * It is the widely used MPU6050 filter (K. Lauszus, TKJ Electronics) with
 *
 *   F = [[1, -dt], [0, 1]],  B = [dt, 0]',  H = [1, 0],
 *   Q = diag(q_angle, q_bias) * dt,  R = r.
 *
 * The covariance is carried as D P D / r with D = diag(1, dt), the covariance
 * of [angle, dt bias] in units of R: F becomes [[1, -1], [0, 1]], so the
 * predict step is additions only; the a posteriori D P D / r = [K0, dt K1;
 * dt K1, .] needs no product; Q is scaled once per tuning and dt. The gain
 * is the same K = P H' / S. P's recursion does not depend on the data
 * (only on dt, Q and R), so once a step leaves it unchanged to the bit it
 * stays there and so does K: from then on the step skips it (~2/3 of the
 * filter's work) and is bit for bit the step it would have computed.
 *
 * Portable C99, no AVR includes; float only (the AVR has no double).
 */
#ifndef KALMAN_H
#define KALMAN_H

#include <stdint.h>

/* Filter state and tuning. Plain data: the caller owns the storage. */
typedef struct {
    float angle_deg; /* a posteriori tilt estimate */
    float bias_dps;  /* a posteriori gyro bias estimate */
    /* a posteriori D P D / r: P00 / r, dt P01 / r (= dt P10 / r), dt^2 P11 / r, consecutive
     * (kf_covariance gives P) */
    float p00_r, p01_r, p11_r;
    float q_angle;   /* process noise of the angle, deg^2/s */
    float q_bias;    /* process noise of the bias, (deg/s)^2/s */
    float r;         /* measurement noise of the accelerometer angle, deg^2 */
    float dt_s, inv_dt, q_angle_dt_r, q_bias_dt3_r; /* cached for the last dt: 1 / dt and D Q dt D / r */
    float k0, k1;    /* the gain at P's fixed point (valid while steady) */
    uint8_t steady;  /* P reached its fixed point for this dt and tuning */
} kf_t;

/* Set the tuning (q_angle deg^2/s, q_bias (deg/s)^2/s, r deg^2); keeps the state. */
void kf_tune(kf_t *kf, float q_angle, float q_bias, float r);

/* Reset the state to (angle_deg, bias_dps) with P = 0 (the state is taken as exact). */
void kf_reset(kf_t *kf, float angle_deg, float bias_dps);

/*
 * One predict + correct step: gyro rate (deg/s) over dt_s, then the
 * accelerometer angle (deg). Returns the new angle estimate in degrees.
 * Exactly one division (1/S) until P's fixed point, none after it.
 */
float kf_step(kf_t *kf, float acc_angle_deg, float gyro_rate_dps, float dt_s);

/* The a posteriori covariance in deg^2, deg^2/s, (deg/s)^2: p[0] = P00, p[1] = P01 = P10,
 * p[2] = P11. */
void kf_covariance(const kf_t *kf, float p[3]);

#endif
