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
 * Portable C99, no AVR includes; float only (the AVR has no double).
 */
#ifndef KALMAN_H
#define KALMAN_H

/* Filter state and tuning. Plain data: the caller owns the storage. */
typedef struct {
    float angle_deg; /* a posteriori tilt estimate */
    float bias_dps;  /* a posteriori gyro bias estimate */
    float p00, p01, p10, p11; /* error covariance P (deg^2, deg^2/s, (deg/s)^2) */
    float q_angle;   /* process noise of the angle, deg^2/s */
    float q_bias;    /* process noise of the bias, (deg/s)^2/s */
    float r;         /* measurement noise of the accelerometer angle, deg^2 */
    float dt_s, q_angle_dt, q_bias_dt; /* cached Q dt for the last dt */
} kf_t;

/* Set the tuning (q_angle deg^2/s, q_bias (deg/s)^2/s, r deg^2); keeps the state. */
void kf_tune(kf_t *kf, float q_angle, float q_bias, float r);

/* Reset the state to (angle_deg, bias_dps) with P = 0 (the state is taken as exact). */
void kf_reset(kf_t *kf, float angle_deg, float bias_dps);

/*
 * One predict + correct step: gyro rate (deg/s) over dt_s, then the
 * accelerometer angle (deg). Returns the new angle estimate in degrees.
 * Exactly one division (1/S), so the AVR cost stays low.
 */
float kf_step(kf_t *kf, float acc_angle_deg, float gyro_rate_dps, float dt_s);

#endif
