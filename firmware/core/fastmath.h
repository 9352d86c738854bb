/*
 * fastmath.h - cheap float math for the control loop.
 *
 * avr-libc's atan2f costs a few thousand cycles; the loop needs one per
 * iteration. fm_atan2_deg uses an octant reduction and the degree-9 minimax
 * polynomial of Abramowitz & Stegun 4.4.49 (|error| <= 1e-5 rad = 6e-4 deg),
 * far below the MPU6050 accelerometer angle noise (~0.1 deg rms at DLPF 3).
 * The host test measures the actual worst case in float32.
 */
#ifndef FASTMATH_H
#define FASTMATH_H

#define FM_PI_F 3.14159265358979f
#define FM_DEG_PER_RAD 57.2957795130823f
#define FM_RAD_PER_DEG 0.0174532925199433f

/* atan2(y, x) in degrees, in [-180, 180]; returns 0 for (0, 0). One division. */
float fm_atan2_deg(float y, float x);

#endif
