/*
 * test_fastmath.c - worst-case error of fm_atan2_deg against libm atan2.
 *
 * Sweeps raw accelerometer pairs over the whole int16 range of the sensor
 * (+-2 g at 16384 LSB/g), in every quadrant, plus the axes and the octant
 * boundaries, every fraction t = min/max the 16-bit quotient can take, and
 * requires the error to stay within the bound fastmath.h derives (0.0011
 * deg; the accelerometer angle noise is ~0.15 deg rms). Every entry of the
 * atan table is checked against libm, and the fixed-point angle's conversion.
 */
#include <math.h>
#include <stdio.h>

#include "check.h"
#include "fastmath.h"

static double err_deg(int y, int x)
{
    const double ref = atan2((double)y, (double)x) * 180.0 / M_PI;
    double e = fabs((double)fm_atan2_deg((int16_t)y, (int16_t)x) - ref);
    if (e > 180.0) {
        e = 360.0 - e; /* +-180 are the same angle */
    }
    return e;
}

/* The bound of fastmath.h: t's rounding + half a table unit + the line + the angle unit. */
#define ATAN2_MAX_ERR_DEG 0.00113

int main(void)
{
    /* The table: every entry as its comment says, neighbours within 8 bits of each other. */
    for (uint16_t i = 0; i <= FM_ATAN_TAB_N; i++) {
        const double deg = atan((double)i / FM_ATAN_TAB_N) * 180.0 / M_PI;
        CHECK_EQ_INT(fm_atan_tab_entry(i), lround(deg * 1024.0));
        if (i > 0u) {
            CHECK(fm_atan_tab_entry(i) - fm_atan_tab_entry(i - 1u) <= 255);
        }
    }
    double max_err = 0.0;
    long n = 0;
    /* Every quotient: the largest denominator with each numerator below it, in the first
     * octant and the steep one (and a small denominator, where t is coarse). */
    const int den[] = {32768, 32767, 16384, 1000, 7};
    for (unsigned k = 0; k < sizeof den / sizeof den[0]; k++) {
        const int big = den[k] == 32768 ? -32768 : den[k]; /* int16: 32768 only as -32768 */
        for (int num = 0; num <= den[k] && num <= 32767; num++) {
            const double e = fmax(err_deg(num, big), err_deg(big, num));
            if (e > max_err) {
                max_err = e;
            }
            n += 2;
        }
    }
    for (int x = -32768; x <= 32767; x += 61) {
        for (int y = -32768; y <= 32767; y += 67) {
            const double e = err_deg(y, x);
            if (e > max_err) {
                max_err = e;
            }
            n++;
        }
    }
    /* Axes, diagonals and tiny vectors: where the octant logic could slip. */
    const int edge[] = {-32768, -16384, -1, 0, 1, 2, 16384, 32767};
    for (unsigned i = 0; i < sizeof edge / sizeof edge[0]; i++) {
        for (unsigned j = 0; j < sizeof edge / sizeof edge[0]; j++) {
            if (edge[i] == 0 && edge[j] == 0) {
                continue;
            }
            const double e = err_deg(edge[i], edge[j]);
            if (e > max_err) {
                max_err = e;
            }
            n++;
        }
    }
    printf("fm_atan2_deg: max error %.6f deg over %ld raw pairs\n", max_err, n);
    CHECK(max_err <= ATAN2_MAX_ERR_DEG);
    CHECK_NEAR(fm_atan2_deg(0, 0), 0.0, 0.0);
    CHECK_NEAR(fm_atan2_deg(0, 5), 0.0, 0.0);
    CHECK_NEAR(fm_atan2_deg(100, 100), 45.0, 0.0);
    CHECK_NEAR(fm_atan2_deg(1, 0), 90.0, 0.0);
    CHECK_NEAR(fm_atan2_deg(-1, 0), -90.0, 0.0);
    CHECK_NEAR(fm_atan2_deg(0, -1), 180.0, 0.0);
    CHECK_NEAR(fm_atan2_deg(-32768, -32768), -135.0, 0.0);
    /* Leaning backward by 10 deg: ax = +g sin(10), az = g cos(10) -> +10 deg. */
    CHECK_NEAR(fm_atan2_deg(2845, 16135), 10.0, 2e-3);
    /* The fixed-point angle: 2^-12 degree, and its conversion exact (below 2^24 units). */
    CHECK_EQ_INT(fm_atan2_fixed(-1, 0), -(90L << FM_ANGLE_FRAC_BITS));
    CHECK_EQ_INT(fm_atan2_fixed(0, -7), 180L << FM_ANGLE_FRAC_BITS);
    const int32_t fixed[] = {0, 1, -1, 4095, -4096, 737280, -737280, 16777215, -123457};
    for (unsigned i = 0; i < sizeof fixed / sizeof fixed[0]; i++) {
        CHECK_NEAR(fm_fixed_to_float(fixed[i], FM_ANGLE_FRAC_BITS),
                   ldexp((double)fixed[i], -FM_ANGLE_FRAC_BITS), 0.0);
    }
    /* fm_abs_gt against the float comparison over signs, magnitudes and limits. */
    const float vals[] = {0.0f, -0.0f, 1e-30f, 44.999f, 45.0f, 45.001f, -45.001f, -44.0f, 1e30f,
                          -1e30f, INFINITY, -INFINITY};
    const float limits[] = {0.0f, 10.0f, 45.0f, 80.0f};
    for (unsigned i = 0; i < sizeof vals / sizeof vals[0]; i++) {
        for (unsigned j = 0; j < sizeof limits / sizeof limits[0]; j++) {
            CHECK_EQ_INT(fm_abs_gt(vals[i], limits[j]), fabsf(vals[i]) > limits[j]);
        }
    }
    CHECK_EQ_INT(fm_abs_gt(NAN, 45.0f), 1); /* a NaN angle trips the interlock */
    CHECK_EQ_INT(fm_abs_gt(-NAN, 45.0f), 1);
    return check_exit("test_fastmath");
}
