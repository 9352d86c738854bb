/*
 * lqr.c - see lqr.h.
 */
#include "lqr.h"

#include <string.h>

#include "fastmath.h"

float lqr_u(const lqr_gains_t *k, const lqr_state_t *s, uint8_t with_x)
{
    float kx = k->k_phi * s->phi_rad + k->k_phidot * s->phidot_radps;
    if (with_x) {
        kx += k->k_x * s->x_m + k->k_xdot * s->xdot_mps;
    }
    return -kx;
}

float lqr_saturate(float u, float u_max)
{
    /* On the IEEE bits (u_max > 0): no float compare, ~10x cheaper on the AVR. */
    const uint32_t b = fm_bits(u);
    const uint32_t mag = b & 0x7FFFFFFFUL;
    if (mag > 0x7F800000UL) { /* NaN: never let it reach the motors */
        return 0.0f;
    }
    if (mag > fm_bits(u_max)) {
        return (b & 0x80000000UL) ? -u_max : u_max;
    }
    return u;
}

float lqr_cost_rate(const lqr_weights_t *w, const lqr_state_t *s, float u, uint8_t with_x)
{
    float c = w->q_phi * s->phi_rad * s->phi_rad + w->q_phidot * s->phidot_radps * s->phidot_radps +
              w->r * u * u;
    if (with_x) {
        /* A zero weight (q_xdot in the default 4-state design) costs a bit test, not two
         * multiplications and an addition (~330 AVR cycles). */
        if (fm_bits(w->q_x) != 0u) {
            c += w->q_x * s->x_m * s->x_m;
        }
        if (fm_bits(w->q_xdot) != 0u) {
            c += w->q_xdot * s->xdot_mps * s->xdot_mps;
        }
    }
    return c;
}

uint8_t lqr_duty(float u_sat, float duty_per_n, float *residual, uint8_t *forward)
{
    /* Error feedback: what the last rounding left out joins this duty, so the duty's mean is
     * the exact u. Without it |u| below half a step (0.02 N at u_max 10 N) drives nothing: a
     * dead band that the balance loop rides as a +-0.04 deg limit cycle and that swallows a
     * gentle position loop's force entirely (k_x 0.18 N/m x 10 cm). */
    const float want = u_sat * duty_per_n + *residual;
    const uint32_t b = fm_bits(want);
    *forward = !(b & 0x80000000UL) && b != 0u; /* want > 0 (never NaN) */
    float mag;
    const uint32_t mag_bits = b & 0x7FFFFFFFUL;
    memcpy(&mag, &mag_bits, sizeof mag);
    const float d = mag + 0.5f; /* round half up; >= 0.5 */
    uint8_t duty = 255u;
    if (fm_bits(d) < 0x437F0000UL) { /* d < 255.0f */
        duty = (uint8_t)d;
    }
    /* |want| <= 255 + 1/2 (|u_sat| <= u_max), so the residual stays within +-1/2: no windup. */
    const float sent = (float)duty;
    *residual = *forward ? want - sent : want + sent;
    return duty;
}
