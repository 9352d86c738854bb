/*
 * accel_comp.c - see accel_comp.h.
 */
#include "accel_comp.h"

void accomp_reset(accomp_t *c)
{
    c->sum_prev = 0;
    c->dsum_prev = 0;
    c->primed = 0;
    c->acc16 = 0;
}

void accomp_set_scale(accomp_t *c, float m_per_count, float inv_dt)
{
    /* x'' = d2 * m / dt^2; in accelerometer counts: / g * 16384 (28,500 at 500 Hz, 1496 cpr). */
    c->lsb_per_d2 =
        (int32_t)(m_per_count * inv_dt * inv_dt * (ACCOMP_LSB_PER_G / ACCOMP_G_MPS2) + 0.5f);
}

int16_t accomp_step(accomp_t *c, int32_t enc_sum)
{
    const int32_t dsum = enc_sum - c->sum_prev;
    c->sum_prev = enc_sum;
    if (c->primed < 2u) {
        /* No velocity yet (first step) or no acceleration yet (second). */
        c->dsum_prev = dsum;
        c->primed++;
        return 0;
    }
    int32_t d2 = dsum - c->dsum_prev;
    c->dsum_prev = dsum;
    if (d2 > ACCOMP_D2_MAX) {
        d2 = ACCOMP_D2_MAX;
    } else if (d2 < -ACCOMP_D2_MAX) {
        d2 = -ACCOMP_D2_MAX;
    }
    /* y += alpha (s d2 - y) with Y = y / alpha: Y += s d2 - Y alpha (arithmetic shifts). */
    c->acc16 += c->lsb_per_d2 * d2 - (c->acc16 >> ACCOMP_SHIFT);
    const int32_t out = c->acc16 >> ACCOMP_SHIFT;
    if (out > 32767) {
        return 32767;
    }
    if (out < -32768) {
        return -32768;
    }
    return (int16_t)out;
}
