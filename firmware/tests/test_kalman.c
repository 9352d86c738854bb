/*
 * test_kalman.c - the angle + bias filter on cases with known answers.
 * (The step-by-step reference comparison with filterpy is in tests/firmware/.)
 */
#include <string.h>

#include "check.h"
#include "kalman.h"

/* One step by hand in double from P = 0: the textbook formulas, not the code's. */
static void test_first_step(void)
{
    kf_t kf;
    kf_tune(&kf, 0.001f, 0.003f, 1.0f);
    kf_reset(&kf, 0.0f, 0.0f);
    const double dt = 0.002, z = 3.0, rate = 10.0;
    kf_step(&kf, (float)z, (float)rate, (float)dt);
    const double a_pred = dt * rate;
    const double p00 = 0.001 * dt, p11 = 0.003 * dt;
    const double k0 = p00 / (p00 + 1.0);
    CHECK_NEAR(kf.angle_deg, a_pred + k0 * (z - a_pred), 1e-7);
    CHECK_NEAR(kf.bias_dps, 0.0, 1e-9);
    float p[3];
    kf_covariance(&kf, p);
    CHECK_NEAR(p[0], (1.0 - k0) * p00, 1e-10);
    CHECK_NEAR(p[2], p11, 1e-10);
}

/* Still robot at 5 deg with a gyro offset of 1.5 dps: angle -> 5, bias -> 1.5. */
static void test_converges_to_angle_and_bias(void)
{
    kf_t kf;
    kf_tune(&kf, 0.001f, 0.003f, 1.0f);
    kf_reset(&kf, 0.0f, 0.0f);
    for (int i = 0; i < 500 * 120; i++) {
        kf_step(&kf, 5.0f, 1.5f, 0.002f);
    }
    CHECK_NEAR(kf.angle_deg, 5.0, 1e-3);
    CHECK_NEAR(kf.bias_dps, 1.5, 1e-3);
    /* P stays positive. */
    float p[3];
    kf_covariance(&kf, p);
    CHECK(p[0] > 0.0f && p[2] > 0.0f);
}

/* A pure gyro ramp with a calibrated bias is integrated, the accelerometer only nudges. */
static void test_tracks_rotation(void)
{
    kf_t kf;
    kf_tune(&kf, 0.001f, 0.003f, 1.0f);
    kf_reset(&kf, 0.0f, 2.0f);
    float truth = 0.0f;
    for (int i = 0; i < 500; i++) { /* 1 s at 20 dps */
        truth += 20.0f * 0.002f;
        kf_step(&kf, truth, 22.0f, 0.002f);
    }
    CHECK_NEAR(kf.angle_deg, 20.0, 0.05);
}

/* The same recursion written out plainly (D P D / r, see kalman.h), every step computed: what
 * kf_step must equal to the bit once it skips P at its fixed point. */
typedef struct {
    float angle, bias, p00, p01, p11;
} plain_kf_t;

static void plain_step(plain_kf_t *f, float q_angle, float q_bias, float r, float z, float rate,
                       float dt)
{
    const float inv_dt = 1.0f / dt, dt_r = dt / r;
    const float qa = q_angle * dt_r, qb = q_bias * dt_r * dt * dt;
    f->angle += dt * (rate - f->bias);
    const float p00 = f->p00 + (f->p11 - f->p01 - f->p01 + qa);
    const float p01 = f->p01 - f->p11;
    const float p11 = f->p11 + qb;
    const float s_inv = 1.0f / (p00 + 1.0f);
    const float k0 = p00 * s_inv, k1_dt = p01 * s_inv;
    f->p00 = k0;
    f->p01 = k1_dt;
    f->p11 = p11 - k1_dt * p01;
    const float y = z - f->angle;
    f->angle += k0 * y;
    f->bias += k1_dt * inv_dt * y;
}

static int same_bits(float a, float b)
{
    return memcmp(&a, &b, sizeof a) == 0;
}

/* P reaches its fixed point (the paper's tuning at 500 Hz: after 3,500 steps, 7 s) and the
 * filter then skips its recursion, bit for bit the same as computing it; a new tuning or
 * dt runs it again until the new fixed point. Inputs: a rocking, noisy robot. */
static void test_fixed_point_skip_is_exact(void)
{
    kf_t kf;
    plain_kf_t ref = {0.0f, 0.0f, 0.0f, 0.0f, 0.0f};
    float q_angle = 0.001f, q_bias = 0.003f, r = 1.0f, dt = 0.002f;
    kf_tune(&kf, q_angle, q_bias, r);
    kf_reset(&kf, 0.0f, 0.0f);
    uint32_t seed = 12345u;
    int steady_at = -1, mismatches = 0, steady_after_retune = -1;
    for (int i = 0; i < 24000; i++) {
        if (i == 12000) { /* a new tuning and rate: P is still there, its fixed point is not */
            q_angle = 0.002f;
            r = 0.5f;
            dt = 0.004f;
            kf_tune(&kf, q_angle, q_bias, r);
            CHECK(kf.steady);
        }
        seed = seed * 1103515245u + 12345u;
        const float noise = (float)((seed >> 16) & 0x3FFu) / 1024.0f - 0.5f;
        const float z = 8.0f * (float)((i % 700) - 350) / 350.0f + noise;
        const float rate = 1.7f + 0.1f * noise;
        kf_step(&kf, z, rate, dt);
        plain_step(&ref, q_angle, q_bias, r, z, rate, dt);
        mismatches += !same_bits(kf.angle_deg, ref.angle) || !same_bits(kf.bias_dps, ref.bias) ||
                      !same_bits(kf.p00_r, ref.p00) || !same_bits(kf.p01_r, ref.p01) ||
                      !same_bits(kf.p11_r, ref.p11);
        if (kf.steady && steady_at < 0) {
            steady_at = i;
        }
        if (i >= 12000 && kf.steady && steady_after_retune < 0) {
            steady_after_retune = i;
        }
        if (i == 12000) {
            CHECK(!kf.steady); /* the first step after the change runs P */
        }
    }
    printf("kf fixed point: step %d (default tuning), step %d after the new tuning\n", steady_at,
           steady_after_retune - 12000);
    CHECK_EQ_INT(mismatches, 0);
    CHECK(steady_at > 1000 && steady_at < 12000);
    CHECK(steady_after_retune > 12000);
    /* kf_reset starts P again from 0 */
    kf_reset(&kf, 0.0f, 0.0f);
    CHECK(!kf.steady);
}

int main(void)
{
    test_first_step();
    test_converges_to_angle_and_bias();
    test_tracks_rotation();
    test_fixed_point_skip_is_exact();
    return check_exit("test_kalman");
}
