/*
 * lqr.c - see lqr.h.
 */
#include "lqr.h"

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
    if (u > u_max) {
        return u_max;
    }
    if (u < -u_max) {
        return -u_max;
    }
    if (u != u) { /* NaN fails every comparison: never let it reach the motors */
        return 0.0f;
    }
    return u;
}

float lqr_cost_rate(const lqr_weights_t *w, const lqr_state_t *s, float u, uint8_t with_x)
{
    float c = w->q_phi * s->phi_rad * s->phi_rad + w->q_phidot * s->phidot_radps * s->phidot_radps +
              w->r * u * u;
    if (with_x) {
        c += w->q_x * s->x_m * s->x_m + w->q_xdot * s->xdot_mps * s->xdot_mps;
    }
    return c;
}

uint8_t lqr_duty(float u_sat, float duty_per_n, uint8_t *forward)
{
    float mag = u_sat;
    *forward = u_sat > 0.0f;
    if (mag < 0.0f) {
        mag = -mag;
    }
    float d = mag * duty_per_n + 0.5f; /* round half up; mag <= u_max keeps d <= 255.5 */
    if (d >= 255.0f) {
        return 255u;
    }
    if (!(d > 0.0f)) {
        return 0u;
    }
    return (uint8_t)d;
}
