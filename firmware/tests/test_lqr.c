/*
 * test_lqr.c - feedback law, saturation, duty mapping and cost integrand.
 */
#include <math.h>

#include "check.h"
#include "lqr.h"

static const lqr_gains_t paper = {0.0f, 0.0f, 29.6942f, 4.1158f};

static void test_feedback_sign(void)
{
    /* Leaning backward (phi > 0): the law pushes backward (u < 0) ... per u = -K x. */
    const lqr_state_t s = {0.0f, 0.0f, 0.1f, 0.0f};
    CHECK_NEAR(lqr_u(&paper, &s, 0), -2.96942, 1e-5);
    CHECK_NEAR(lqr_u(&paper, &s, 1), -2.96942, 1e-5);
    const lqr_state_t s2 = {0.5f, -0.25f, -0.05f, 0.2f};
    const lqr_gains_t k = {2.0f, 3.0f, 29.6942f, 4.1158f};
    CHECK_NEAR(lqr_u(&k, &s2, 1), -(2.0 * 0.5 + 3.0 * -0.25 + 29.6942 * -0.05 + 4.1158 * 0.2), 1e-5);
}

static void test_saturation_and_duty(void)
{
    CHECK_NEAR(lqr_saturate(12.0f, 10.0f), 10.0, 0.0);
    CHECK_NEAR(lqr_saturate(-12.0f, 10.0f), -10.0, 0.0);
    CHECK_NEAR(lqr_saturate(3.5f, 10.0f), 3.5, 0.0);
    CHECK_NEAR(lqr_saturate(NAN, 10.0f), 0.0, 0.0);
    CHECK_NEAR(lqr_saturate(-NAN, 10.0f), 0.0, 0.0);
    CHECK_NEAR(lqr_saturate(INFINITY, 10.0f), 10.0, 0.0);
    CHECK_NEAR(lqr_saturate(-INFINITY, 10.0f), -10.0, 0.0);
    CHECK_NEAR(lqr_saturate(10.0f, 10.0f), 10.0, 0.0);
    CHECK_NEAR(lqr_saturate(-9.999f, 10.0f), -9.999, 1e-6);
    CHECK_NEAR(lqr_saturate(-0.0f, 10.0f), 0.0, 0.0);
    uint8_t fwd = 9;
    int16_t res = 0;
    const float k64 = 1632.0f; /* 64 * 255 / u_max at u_max = 10 N */
    /* One call from a zero residual: round(|u| / u_max * 255), the residual what was left. */
    CHECK_EQ_INT(lqr_duty(10.0f, k64, &res, &fwd), 255);
    CHECK_EQ_INT(fwd, 1);
    CHECK_EQ_INT(res, 0);
    CHECK_EQ_INT(lqr_duty(-10.0f, k64, (res = 0, &res), &fwd), 255);
    CHECK_EQ_INT(fwd, 0);
    CHECK_EQ_INT(lqr_duty(5.0f, k64, (res = 0, &res), &fwd), 128); /* 127.5 rounds up */
    CHECK_EQ_INT(res, -32);                                         /* half a step owed */
    CHECK_EQ_INT(lqr_duty(0.0f, k64, (res = 0, &res), &fwd), 0);
    CHECK_EQ_INT(fwd, 0);
    CHECK_EQ_INT(lqr_duty(0.01f, k64, (res = 0, &res), &fwd), 0);
    CHECK_EQ_INT(res, 16); /* 0.255 steps = 16/64 (truncated), kept for the next call */
    CHECK_EQ_INT(lqr_duty(-0.0f, k64, (res = 0, &res), &fwd), 0);
    CHECK_EQ_INT(fwd, 0);
    CHECK_EQ_INT(lqr_duty(9.99f, k64, (res = 0, &res), &fwd), 255); /* 254.7 rounds to 255 */
    CHECK_EQ_INT(lqr_duty(-9.97f, k64, (res = 0, &res), &fwd), 254); /* 254.2 */
    /* Every duty over a fine sweep equals round(|u| / u_max * 255) from a zero residual. */
    for (int i = -2000; i <= 2000; i++) {
        const float u = (float)i * 0.005f;
        res = 0;
        CHECK_EQ_INT(lqr_duty(u, k64, &res, &fwd), (int)floor(fabs((double)u) * 25.5 + 0.5));
        CHECK_EQ_INT(fwd, i > 0);
    }
    /* A force below half a step still drives: u = 0.01 N is 0.255 steps, one step in four. */
    int sum = 0;
    res = 0;
    for (int i = 0; i < 1000; i++) {
        const uint8_t d = lqr_duty(0.01f, k64, &res, &fwd);
        sum += fwd ? d : -d;
        CHECK(d <= 1u);
        CHECK(res >= -32 && res <= 32);
    }
    CHECK_EQ_INT(sum, 250); /* 1000 x 16/64: the conversion truncates to 1/64 step */
    /* Any sequence, saturating ones too: the duties sum to the wanted total within half a
     * step plus the truncation (< 1/64 step a call), never beyond 255, no windup. */
    double wanted = 0.0;
    sum = 0;
    res = 0;
    for (int i = 0; i < 5000; i++) {
        const float u = lqr_saturate(12.0f * sinf((float)i * 0.037f) * cosf((float)i * 0.0011f), 10.0f);
        const uint8_t d = lqr_duty(u, k64, &res, &fwd);
        wanted += (double)u * 25.5;
        sum += fwd ? d : -d;
        CHECK(fabs(wanted - sum) <= 0.5 + (i + 1) / 64.0);
        CHECK(res >= -32 && res <= 32);
    }
    CHECK(fabs(wanted - sum) <= 0.5 + 5000 / 128.0); /* the truncation is toward 0: it cancels */
}

static void test_cost_rate(void)
{
    const lqr_weights_t w = {1.0f, 2.0f, 1650.0f, 25.0f, 3.0f};
    const lqr_state_t s = {0.1f, 0.2f, 0.05f, -0.3f};
    const double expect = 0.01 + 2.0 * 0.04 + 1650.0 * 0.0025 + 25.0 * 0.09 + 3.0 * 4.0;
    CHECK_NEAR(lqr_cost_rate(&w, &s, -2.0f, 1), expect, 1e-4);
    /* Without the x terms: only phi, phi_dot and u count. */
    CHECK_NEAR(lqr_cost_rate(&w, &s, -2.0f, 0), expect - 0.01 - 2.0 * 0.04, 1e-4);
    /* The reduced u ignores x even when the state has it (gains must be 0 to use it). */
    const lqr_gains_t k = {2.0f, 3.0f, 1.0f, 1.0f};
    CHECK_NEAR(lqr_u(&k, &s, 0), -(0.05 - 0.3), 1e-6);
}

int main(void)
{
    test_feedback_sign();
    test_saturation_and_duty();
    test_cost_rate();
    return check_exit("test_lqr");
}
