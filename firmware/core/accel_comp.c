/*
 * accel_comp.c - see accel_comp.h.
 */
#include "accel_comp.h"


void accomp_reset(accomp_t *c)
{
    c->sum_prev = 0;
    c->dsum_prev = 0;
    c->gy_prev = 0;
    c->primed = 0;
    for (uint8_t i = 0; i < ACCOMP_STAGES; i++) {
        c->y[i] = 0;
    }
}

/* Rounded, clamped to [0, lim] (the scales are positive for any valid parameters). */
static int32_t to_units(float v, float lim)
{
    v = v > lim ? lim : v;
    return v > 0.0f ? (int32_t)(v + 0.5f) : 0;
}

void accomp_set_scale(accomp_t *c, float m_per_count, float inv_dt, float wheel_radius_m)
{
    const float deg_per_rad = 57.2957795f;
    const float unit = (float)(1L << ACCOMP_FRAC_BITS);
    /* d2 counts per step^2 = d2 m inv_dt^2 m/s^2 = that / g rad of "tilt" (small angle):
     * 99.7 deg (408,000 units) at 500 Hz, 1496 cpr, r = 32.5 mm. */
    c->per_d2 = to_units(m_per_count * inv_dt * inv_dt * (deg_per_rad / ACCOMP_G_MPS2) * unit,
                         (float)ACCOMP_PER_D2_MAX);
    /* (r + l_imu) phi'' with phi'' = -dgy / 131 deg/s per step: +0.0438 deg per LSB. */
    c->per_dgy = (int16_t)to_units((wheel_radius_m + ACCOMP_L_IMU_M) * inv_dt *
                                       (1.0f / ACCOMP_GYRO_LSB_PER_DPS / ACCOMP_G_MPS2) * unit,
                                   (float)ACCOMP_PER_DGY_MAX);
}

/* a - b modulo 2^32: a glitching counter wraps instead of overflowing (it is clamped next). */
static int32_t wrap_sub(int32_t a, int32_t b)
{
    return (int32_t)((uint32_t)a - (uint32_t)b);
}

int32_t accomp_step_fixed(accomp_t *c, int32_t enc_sum, int16_t gy)
{
    const int32_t dsum = wrap_sub(enc_sum, c->sum_prev);
    c->sum_prev = enc_sum;
    /* Wrapping int16 difference: |dgy| <= 2^15 whatever the readings (a real one is < 300). */
    const int16_t dgy = (int16_t)(uint16_t)((uint16_t)gy - (uint16_t)c->gy_prev);
    c->gy_prev = gy;
    if (c->primed < 2u) {
        /* No velocity yet (first step) or no acceleration yet (second). */
        c->dsum_prev = dsum;
        c->primed++;
        return 0;
    }
    const int32_t d2 = wrap_sub(dsum, c->dsum_prev);
    c->dsum_prev = dsum;
    int8_t d2c = (int8_t)d2;
    if (d2 > ACCOMP_D2_MAX) {
        d2c = ACCOMP_D2_MAX;
    } else if (d2 < -ACCOMP_D2_MAX) {
        d2c = -ACCOMP_D2_MAX;
    }
    /* The chip's acceleration, x'' - l_imu phi'' = rim - (r + l_imu) phi''. */
    int32_t v = c->per_d2 * d2c + (int32_t)c->per_dgy * dgy;
    /* Each stage: y += alpha (v - y), the shift rounding half of the stages up (+2) and half
     * down (+1): a dithering input leaves each stage 0.5 unit above or below its mean, so
     * the pairs cancel (floor alone: 1.5 units low a stage, -0.0015 deg of tilt bias). */
    v = c->y[0] += (v - c->y[0] + 2) >> ACCOMP_SHIFT;
    v = c->y[1] += (v - c->y[1] + 1) >> ACCOMP_SHIFT;
    v = c->y[2] += (v - c->y[2] + 2) >> ACCOMP_SHIFT;
    v = c->y[3] += (v - c->y[3] + 1) >> ACCOMP_SHIFT;
    return v;
}

float accomp_step(accomp_t *c, int32_t enc_sum, int16_t gy)
{
    return fm_fixed_to_float(accomp_step_fixed(c, enc_sum, gy), ACCOMP_FRAC_BITS);
}
