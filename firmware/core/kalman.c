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
    kf->dt_s = 0.0f; /* recompute the Q dt products at the next step */
}

void kf_reset(kf_t *kf, float angle_deg, float bias_dps)
{
    kf->angle_deg = angle_deg;
    kf->bias_dps = bias_dps;
    kf->p00 = 0.0f;
    kf->p01 = 0.0f;
    kf->p10 = 0.0f;
    kf->p11 = 0.0f;
}

float kf_step(kf_t *kf, float acc_angle_deg, float gyro_rate_dps, float dt_s)
{
    /* Q dt changes only with dt or the tuning: keep the products (saves two multiplications). */
    if (memcmp(&dt_s, &kf->dt_s, sizeof dt_s) != 0) { /* bit compare: cheaper than a float one */
        kf->dt_s = dt_s;
        kf->q_angle_dt = kf->q_angle * dt_s;
        kf->q_bias_dt = kf->q_bias * dt_s;
    }

    /* Predict: x = F x + B u, the gyro rate less the estimated bias drives the angle. */
    kf->angle_deg += dt_s * (gyro_rate_dps - kf->bias_dps);

    /*
     * P = F P F' + Q dt, written out for F = [[1, -dt], [0, 1]]:
     *   P00 += dt (dt P11 - P01 - P10) + q_angle dt
     *   P01 -= dt P11,  P10 -= dt P11,  P11 += q_bias dt
     * P starts symmetric (kf_reset) and every step keeps it so (the P01 and
     * P10 updates below are equal term by term), so P10 is carried as P01.
     */
    const float dt_p11 = dt_s * kf->p11;
    kf->p00 += dt_s * (dt_p11 - kf->p01 - kf->p01) + kf->q_angle_dt;
    kf->p01 -= dt_p11;
    kf->p11 += kf->q_bias_dt;

    /*
     * Correct with H = [1, 0]: innovation y = z - angle, S = P00 + R,
     * gain K = P H' / S = [P00, P10] / S. One division, then products.
     */
    const float s_inv = 1.0f / (kf->p00 + kf->r);
    const float k0 = kf->p00 * s_inv;
    const float k1 = kf->p01 * s_inv;
    const float y = acc_angle_deg - kf->angle_deg;
    kf->angle_deg += k0 * y;
    kf->bias_dps += k1 * y;

    /*
     * P = (I - K H) P with the a priori P on the right-hand side. Since
     * 1 - K0 = R / S:  P00 (1 - K0) = R K0  and  P01 (1 - K0) = R K1, one
     * multiplication each instead of a multiply-subtract.
     */
    const float p01 = kf->p01;
    kf->p00 = kf->r * k0;
    kf->p01 = kf->r * k1;
    kf->p11 -= k1 * p01;
    kf->p10 = kf->p01; /* = P10 - K1 P00, the same value */

    return kf->angle_deg;
}
