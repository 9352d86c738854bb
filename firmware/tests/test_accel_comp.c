/*
 * test_accel_comp.c - the chip-acceleration compensation's integer filter under the
 * sanitizers: its step response (the cascade's gain is exactly 1, no bias), a dithering
 * input at rest (zero mean within a few filter units), and the worst inputs and
 * parameters without a signed overflow (UBSan aborts on one). tests/sim/test_accel_comp.py
 * checks the physics through ctypes.
 */
#include <math.h>
#include <stdint.h>

#include "accel_comp.h"
#include "check.h"

#define UNIT_DEG (1.0 / (double)(1L << ACCOMP_FRAC_BITS))

static void paper_scale(accomp_t *c)
{
    accomp_reset(c);
    /* 1496 cpr, r = 32.5 mm, 500 Hz: metres of rim per count of the sum left + right */
    accomp_set_scale(c, 3.14159265f * 0.0325f / 1496.0f, 500.0f, 0.0325f);
}

static void test_scale(void)
{
    accomp_t c;
    paper_scale(&c);
    /* 6.825e-5 m * 500^2 / 9.80665 rad = 99.69 deg; (0.0325 + 0.08) * 500 / 131 / 9.80665 */
    CHECK_NEAR(c.per_d2 * UNIT_DEG, 99.686, 0.01);
    CHECK_NEAR(c.per_dgy * UNIT_DEG, 0.04379, 0.0003);
}

static void test_step_response_settles_to_the_input(void)
{
    /* A ramp of the gyro (constant phi'') settles to per_dgy x slope, and back to 0 once the
     * gyro stops: within the rounding's dead band, at most 2 units a stage (0.0015 deg). */
    accomp_t c;
    paper_scale(&c);
    int16_t gy = 0;
    float out = 0.0f;
    for (int k = 0; k < 400; k++) {
        gy = (int16_t)(gy + 10);
        out = accomp_step(&c, 0, gy);
    }
    CHECK_NEAR(out, 10.0 * c.per_dgy * UNIT_DEG, 2.0 * ACCOMP_STAGES * UNIT_DEG);
    for (int k = 0; k < 400; k++) {
        out = accomp_step(&c, 0, gy);
    }
    CHECK_NEAR(out, 0.0, 2.0 * ACCOMP_STAGES * UNIT_DEG);
}

static void test_dither_at_rest_has_no_mean(void)
{
    /* A still robot on a count edge: the sum steps 0, 2, 0, -2, ... (+-2 count spikes of
     * second difference, +-200 deg a step). The mean of the output is the tilt bias the
     * Kalman filter would follow: a few filter units (2^-12 deg) at most. */
    accomp_t c;
    paper_scale(&c);
    static const int32_t pattern[] = {0, 0, 2, 2, 0, 0, 2, 0, 2, 2, 0, 2};
    double sum = 0.0, peak = 0.0;
    const int n = 12000;
    for (int k = 0; k < n; k++) {
        const float out = accomp_step(&c, pattern[k % 12], 0);
        if (k >= 100) {
            sum += out;
            peak = fabs(out) > peak ? fabs(out) : peak;
        }
    }
    CHECK_NEAR(sum / (n - 100), 0.0, 2.0 * UNIT_DEG); /* measured -0.4 units */
    CHECK(peak < 1.5); /* measured 0.65 deg; the first-order alpha 1/16 filter: 12.9 deg */
}

static void test_extremes_do_not_overflow(void)
{
    /* A 1-count encoder on 0.5 m wheels at 1 kHz: the scales clamp. */
    accomp_t c;
    accomp_reset(&c);
    accomp_set_scale(&c, 3.14159265f * 0.5f, 1000.0f, 0.5f);
    CHECK_EQ_INT(c.per_d2, ACCOMP_PER_D2_MAX);
    CHECK(c.per_dgy <= ACCOMP_PER_DGY_MAX);
    accomp_set_scale(&c, 1e9f, 1e9f, 1e9f);
    CHECK_EQ_INT(c.per_d2, ACCOMP_PER_D2_MAX);
    CHECK_EQ_INT(c.per_dgy, ACCOMP_PER_DGY_MAX);
    int32_t sum = 0;
    for (int k = 0; k < 2000; k++) {
        /* the sum jumping by +-2^30 and the gyro between its rails every step */
        sum = (k & 1) ? -1073741824L : 1073741824L;
        const float out = accomp_step(&c, sum, (k & 1) ? INT16_MIN : INT16_MAX);
        CHECK(isfinite(out));
    }
    for (int i = 0; i < ACCOMP_STAGES; i++) {
        CHECK(c.y[i] < (1L << 30) && c.y[i] > -(1L << 30));
    }
}

/* The integer step and the float one are the same filter: the float is the integer in
 * 2^-ACCOMP_FRAC_BITS degree, and that unit is fm_atan2_fixed's (robot.c subtracts them). */
static void test_fixed_step_is_the_float_step(void)
{
    accomp_t a, b;
    paper_scale(&a);
    paper_scale(&b);
    CHECK_EQ_INT(ACCOMP_FRAC_BITS, FM_ANGLE_FRAC_BITS);
    const int32_t pattern[12] = {0, 3, 7, 12, 12, 10, 5, 2, 2, 4, 9, 15};
    for (int k = 0; k < 400; k++) {
        const int32_t sum = pattern[k % 12] + 15 * (k / 12);
        const int16_t gy = (int16_t)((k % 7) * 40 - 120);
        const int32_t fixed = accomp_step_fixed(&a, sum, gy);
        CHECK_NEAR(accomp_step(&b, sum, gy), fixed * UNIT_DEG, 0.0);
    }
}

int main(void)
{
    test_scale();
    test_step_response_settles_to_the_input();
    test_dither_at_rest_has_no_mean();
    test_extremes_do_not_overflow();
    test_fixed_step_is_the_float_step();
    return check_exit("test_accel_comp");
}
