/*
 * fastmath.h - cheap float math for the control loop.
 *
 * avr-libc's atan2f costs a few thousand cycles; the loop needs one per
 * iteration. fm_atan2_fixed works on the raw integer accelerometer counts
 * and in integers throughout (an 8-bit CPU spends ~120 cycles on a float add
 * or multiply, ~500 on a division): the octant reduction, t = min/max as a
 * rounded 16-bit fraction by a 16-step division, then atan(t) on [0, 1] from
 * a 257-entry table in 2^-10 degree, interpolated linearly, rounded to the
 * fixed-point angle unit. Its error is at most
 *   2^-17 rad (t's rounding, atan' <= 1)            0.00044 deg
 * + half a table unit (2^-11 deg)                   0.00049 deg
 * + (1/256)^2 / 8 * max|atan''| (0.65), the line    0.00007 deg
 * + half the angle unit (2^-13 deg)                 0.00012 deg
 * = 0.0011 deg, far below the MPU6050 accelerometer angle noise (~0.15 deg
 * rms at DLPF 3); the host test measures the worst case against libm over
 * the sensor's whole int16 range and every table entry. The angle stays an
 * integer so that other integer angles (the accelerometer compensation,
 * accel_comp.h) come off it exactly, with one conversion to float after.
 */
#ifndef FASTMATH_H
#define FASTMATH_H

#include <stdint.h>

#define FM_PI_F 3.14159265358979f
#define FM_DEG_PER_RAD 57.2957795130823f
#define FM_RAD_PER_DEG 0.0174532925199433f

/*
 * |v| > limit for a finite limit >= 0, as an integer compare of the IEEE-754
 * bits (positive binary32 values order like their bit patterns): ~10 AVR
 * cycles instead of two ~75-cycle float compares. NaN counts as greater
 * (|NaN| > limit), which is the safe answer for every interlock using it.
 */
uint8_t fm_abs_gt(float v, float limit);

/* The IEEE-754 bits of v (a well-defined type pun). */
uint32_t fm_bits(float v);

/* The fixed-point angle unit of the loop's integer angle paths: 2^-FM_ANGLE_FRAC_BITS deg. */
#define FM_ANGLE_FRAC_BITS 12

/* The atan table: FM_ATAN_TAB_N + 1 entries over t in [0, 1], in 2^-10 degree; the result
 * is assembled in 2^-FM_ATAN_FRAC_BITS degree (the entries times the 8-bit weight). */
#define FM_ATAN_TAB_N 256u
#define FM_ATAN_FRAC_BITS 18
/* Entry i of the table (0 .. FM_ATAN_TAB_N; beyond: the last), for the host test. */
uint16_t fm_atan_tab_entry(uint16_t i);

/* atan2(y, x) for raw sensor counts in 2^-FM_ANGLE_FRAC_BITS degree, in [-180, 180] deg
 * (+-737,280); 0 for (0, 0). */
int32_t fm_atan2_fixed(int16_t y, int16_t x);

/* atan2(y, x) in degrees: fm_atan2_fixed as a float. */
float fm_atan2_deg(int16_t y, int16_t x);

/*
 * v * 2^-frac_bits as a float, exact for |v| < 2^24: one int32 -> float conversion, then
 * the exponent field less frac_bits (an integer subtraction, not a ~150-cycle float
 * multiply); |v| >= 1 stays a normal float and 0 stays 0. Inline, so that a constant
 * frac_bits folds (a variable 32-bit shift would be a loop on the AVR).
 */
static inline float fm_fixed_to_float(int32_t v, uint8_t frac_bits)
{
    union {
        float f;
        uint32_t u;
    } x;
    x.f = (float)v;
    if (v != 0) {
        x.u -= (uint32_t)frac_bits << 23;
    }
    return x.f;
}

#endif
