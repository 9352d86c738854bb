/*
 * test_kalman.c - the angle + bias filter on cases with known answers.
 * (The step-by-step reference comparison with filterpy is in tests/firmware/.)
 */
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
    CHECK_NEAR(kf.p00, (1.0 - k0) * p00, 1e-10);
    CHECK_NEAR(kf.p11, p11, 1e-10);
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
    /* P stays symmetric and positive. */
    CHECK_NEAR(kf.p01, kf.p10, 1e-9);
    CHECK(kf.p00 > 0.0f && kf.p11 > 0.0f);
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

int main(void)
{
    test_first_step();
    test_converges_to_angle_and_bias();
    test_tracks_rotation();
    return check_exit("test_kalman");
}
