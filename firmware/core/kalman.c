/*
 * kalman.c - angle + gyro-bias Kalman filter, see kalman.h for the model.
 */
#include "kalman.h"

#include <string.h>

void kf_tune(kf_t *kf, float q_angle, float q_bias, float r)
{
    kf->q_angle = q_angle;
    kf->q_bias = q_bias;
    kf->r = r;
    kf->dt_s = 0.0f; /* recompute the Q dt / r products at the next step */
}

void kf_reset(kf_t *kf, float angle_deg, float bias_dps)
{
    kf->angle_deg = angle_deg;
    kf->bias_dps = bias_dps;
    kf->p00_r = 0.0f;
    kf->p01_r = 0.0f;
    kf->p11_r = 0.0f;
    kf->steady = 0;
}

float kf_step(kf_t *kf, float acc_angle_deg, float gyro_rate_dps, float dt_s)
{
    /* D Q dt D / r changes only with dt or the tuning (kf_tune clears dt_s): keep it. Either
     * changes P's fixed point, so P runs again until it has found the new one. */
    if (memcmp(&dt_s, &kf->dt_s, sizeof dt_s) != 0) { /* bit compare: cheaper than a float one */
        kf->dt_s = dt_s;
        kf->inv_dt = 1.0f / dt_s;
        const float dt_r = dt_s / kf->r;
        kf->q_angle_dt_r = kf->q_angle * dt_r;
        kf->q_bias_dt3_r = kf->q_bias * dt_r * dt_s * dt_s;
        kf->steady = 0;
    }

    /* Predict: x = F x + B u, the gyro rate less the estimated bias drives the angle. */
    kf->angle_deg += dt_s * (gyro_rate_dps - kf->bias_dps);

    float k0, k1;
    if (kf->steady) {
        k0 = kf->k0;
        k1 = kf->k1;
    } else {
        float before[3];
        memcpy(before, &kf->p00_r, sizeof before);
        /*
         * P = F P F' + Q dt in D P D / r (see kalman.h), F = [[1, -1], [0, 1]] there:
         *   P00 += P11 - P01 - P10 + q_angle dt,  P01 -= P11,  P10 -= P11,  P11 += q_bias dt^3
         * P starts symmetric (kf_reset) and every step keeps it so (the P01 and P10
         * updates are equal term by term), so P10 is carried as P01.
         */
        const float p00 = kf->p00_r + (kf->p11_r - kf->p01_r - kf->p01_r + kf->q_angle_dt_r);
        const float p01 = kf->p01_r - kf->p11_r;
        const float p11 = kf->p11_r + kf->q_bias_dt3_r;
        /*
         * Correct with H = [1, 0]: S / r = P00 / r + 1, gain K = P H' / S = [P00, P10] / S
         * (dt K1 here). One division, then products. P = (I - K H) P with the a priori P on
         * the right: since 1 - K0 = R / S, P00 (1 - K0) / r = K0 and dt P01 (1 - K0) / r =
         * dt K1, and P11 - K1 P01 stays one multiply-subtract.
         */
        const float s_inv = 1.0f / (p00 + 1.0f);
        k0 = p00 * s_inv;
        const float k1_dt = p01 * s_inv;
        kf->p00_r = k0;
        kf->p01_r = k1_dt;
        kf->p11_r = p11 - k1_dt * p01;
        k1 = k1_dt * kf->inv_dt;
        if (memcmp(before, &kf->p00_r, sizeof before) == 0) {
            /* A fixed point of the recursion: every later step computes this P and K. */
            kf->steady = 1;
            kf->k0 = k0;
            kf->k1 = k1;
        }
    }

    /* innovation y = z - angle */
    const float y = acc_angle_deg - kf->angle_deg;
    kf->angle_deg += k0 * y;
    kf->bias_dps += k1 * y;
    return kf->angle_deg;
}

void kf_covariance(const kf_t *kf, float p[3])
{
    const float inv_dt_r = kf->inv_dt * kf->r;
    p[0] = kf->p00_r * kf->r;
    p[1] = kf->p01_r * inv_dt_r;
    p[2] = kf->p11_r * inv_dt_r * kf->inv_dt;
}
