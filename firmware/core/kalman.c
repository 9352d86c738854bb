/*
 * kalman.c - angle + gyro-bias Kalman filter, see kalman.h for the model.
 */
#include "kalman.h"

void kf_tune(kf_t *kf, float q_angle, float q_bias, float r)
{
    kf->q_angle = q_angle;
    kf->q_bias = q_bias;
    kf->r = r;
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
    /* Predict: x = F x + B u, the gyro rate less the estimated bias drives the angle. */
    kf->angle_deg += dt_s * (gyro_rate_dps - kf->bias_dps);

    /*
     * P = F P F' + Q dt, written out for F = [[1, -dt], [0, 1]]:
     *   P00 += dt (dt P11 - P01 - P10 + q_angle)
     *   P01 -= dt P11,  P10 -= dt P11,  P11 += q_bias dt
     */
    kf->p00 += dt_s * (dt_s * kf->p11 - kf->p01 - kf->p10 + kf->q_angle);
    kf->p01 -= dt_s * kf->p11;
    kf->p10 -= dt_s * kf->p11;
    kf->p11 += kf->q_bias * dt_s;

    /*
     * Correct with H = [1, 0]: innovation y = z - angle, S = P00 + R,
     * gain K = P H' / S = [P00, P10] / S. One division, then products.
     */
    const float s_inv = 1.0f / (kf->p00 + kf->r);
    const float k0 = kf->p00 * s_inv;
    const float k1 = kf->p10 * s_inv;
    const float y = acc_angle_deg - kf->angle_deg;
    kf->angle_deg += k0 * y;
    kf->bias_dps += k1 * y;

    /* P = (I - K H) P, using the a priori P00 and P01 on the right-hand side. */
    const float p00 = kf->p00;
    const float p01 = kf->p01;
    kf->p00 -= k0 * p00;
    kf->p01 -= k0 * p01;
    kf->p10 -= k1 * p00;
    kf->p11 -= k1 * p01;

    return kf->angle_deg;
}
