/*
 * lqr.h - state feedback, saturation, PWM duty and the running cost J.
 *
 * State in SI units, phi in rad (the paper's K is for rad):
 *   u = -(k_x x + k_xdot xdot + k_phi phi + k_phidot phidot)   [N]
 * saturated to [-u_max, u_max]; the L298 gets duty = round(|u| / u_max * 255)
 * with the direction from the sign of u (positive = forward, +x).
 * J accumulates (q_x x^2 + q_xdot xdot^2 + q_phi phi^2 + q_phidot phidot^2
 * + r u^2) dt with the applied (saturated) u.
 * The functions are plain linear algebra: any consistent units work. The
 * robot calls them with gains and weights pre-scaled to its loop units
 * (encoder counts, degrees, weights times dt; robot.c derive_lqr), so the
 * loop itself converts nothing.
 */
#ifndef LQR_H
#define LQR_H

#include <stdint.h>

typedef struct {
    float x_m;          /* wheel position, + forward */
    float xdot_mps;     /* wheel speed */
    float phi_rad;      /* tilt from upright, + top leaning backward */
    float phidot_radps; /* tilt rate */
} lqr_state_t;

typedef struct {
    float k_x, k_xdot, k_phi, k_phidot;
} lqr_gains_t;

typedef struct {
    float q_x, q_xdot, q_phi, q_phidot, r;
} lqr_weights_t;

/*
 * Unsaturated control u = -K x in N. With with_x = 0 the x and xdot terms
 * are skipped (the paper's reduced design has k_x = k_xdot = 0): the same
 * value for zero gains, in half the float operations.
 */
float lqr_u(const lqr_gains_t *k, const lqr_state_t *s, uint8_t with_x);

/* u clamped to [-u_max, u_max]; NaN maps to 0 (motors off rather than full). */
float lqr_saturate(float u, float u_max);

/* Instantaneous cost x'Qx + r u^2 (J's integrand); with_x as for lqr_u. */
float lqr_cost_rate(const lqr_weights_t *w, const lqr_state_t *s, float u, uint8_t with_x);

/*
 * PWM duty 0..255 for a saturated u; duty64_per_n = 64 * 255 / u_max
 * (precomputed when parameters change, so the loop has no division).
 * *forward is set to 1 when the duty drives toward +x, else 0. *residual64
 * carries the rounding error, in 1/64 duty steps, from one call to the next
 * (first-order error feedback, within +-1/2 step): over a few iterations the
 * mean duty is u * 255 / u_max, not rounded. Start it at 0.
 */
uint8_t lqr_duty(float u_sat, float duty64_per_n, int16_t *residual64, uint8_t *forward);

/*
 * The same quantiser on a duty already in 1/64 steps (|want64| <= 16320 = 64 * 255):
 * lqr_duty is lqr_quantise64(u_sat * duty64_per_n). The drive (drive.h) builds each
 * wheel's want64 from its motor model and quantises it here.
 */
uint8_t lqr_quantise64(int16_t want64, int16_t *residual64, uint8_t *forward);

#endif
