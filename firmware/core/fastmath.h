/*
 * fastmath.h - cheap float math for the control loop.
 *
 * avr-libc's atan2f costs a few thousand cycles; the loop needs one per
 * iteration. fm_atan2_deg works on the raw integer accelerometer counts: the
 * octant reduction is integer work (free on an 8-bit CPU, where a float
 * compare costs ~60 cycles), then one division t = min/max and a degree-7
 * odd minimax polynomial for atan(t) on [0, 1] (|error| <= 8.2e-5 rad =
 * 0.0047 deg), far below the MPU6050 accelerometer angle noise (~0.15 deg
 * rms at DLPF 3). The host test measures the actual worst case in float32
 * over the sensor's whole int16 range.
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

/* atan2(y, x) in degrees, in [-180, 180], for raw sensor counts; 0 for (0, 0). */
float fm_atan2_deg(int16_t y, int16_t x);

#endif
