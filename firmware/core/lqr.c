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

uint8_t lqr_duty(float u_sat, float duty64_per_n, int16_t *residual64, uint8_t *forward)
{
    /* |u_sat| <= u_max keeps |want| <= 16320: no overflow, no windup (see lqr_quantise64). */
    return lqr_quantise64((int16_t)(u_sat * duty64_per_n), residual64, forward);
}

uint8_t lqr_quantise64(int16_t want64, int16_t *residual64, uint8_t *forward)
{
    /* Error feedback: what the last rounding left out joins this duty, so the duty's mean is
     * the wanted one (to 1/64 step, the truncation of the conversion). Without it |u| below
     * half a step (0.02 N at u_max 10 N) drives nothing, a dead band the balance loop rides
     * as a +-0.04 deg limit cycle. In 1/64 steps, integer: a float add and compare cheaper
     * than plain rounding was. |want64| <= 16320 keeps |want| <= 16320 + 32. */
    const int16_t want = (int16_t)(want64 + *residual64);
    const uint8_t neg = want < 0;
    uint16_t duty = (uint16_t)((uint16_t)(neg ? -want : want) + 32u) >> 6; /* round half up */
    if (duty > 255u) {
        duty = 255u;
    }
    const int16_t sent = (int16_t)(duty << 6);
    *residual64 = neg ? (int16_t)(want + sent) : (int16_t)(want - sent);
    *forward = want > 0;
    return (uint8_t)duty;
}
