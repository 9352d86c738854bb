/*
 * accel_comp.h - remove the cart's acceleration from the accelerometer.
 *
 * The MPU6050 measures specific force, so the wheels' acceleration x'' enters
 * ax: ax = x'' cos(phi) + g sin(phi) - l_imu phi'' (hardware contract axes).
 * A steady accelerating lean (x'' = -g tan phi, phi'' = 0) then reads ax = 0,
 * "upright", and the gyro reads "still": neither sensor sees it, and the
 * angle + bias filter follows it. With the paper's 2-state LQR this is an
 * unstable closed-loop mode (+0.70 /s with R = 1, +1.19 /s with R = 0.03 on
 * the eq. (3)/(6) plant with the chip 8 cm above the axle, 500 Hz). The wheel
 * encoders do see it: their second difference is the rim's acceleration
 * x'' + r phi'' (the count follows the wheel angle relative to the body).
 * Subtracting it, low-passed (a first-order filter with alpha = 1/16 per
 * step: a 31 ms time constant at 500 Hz, which also smooths the count
 * quantisation), leaves g sin(phi) - (l_imu + r) phi'', whose slow part is
 * the tilt. Assumes rolling without slip.
 *
 * The subtraction is linear, from the angle (phi_acc = atan2(ax, az) - rim /
 * 16384 rad), not inside the atan2: at 1496 cpr and 500 Hz one count of the
 * second difference is 1,782 counts of ax (6 deg) through the filter, and a
 * robot rolling at v meets a train of such spikes whose shape depends on v.
 * Through the atan2's curvature they left a tilt bias of +1.5 deg per m/s
 * (measured on the real ELF in the simulator), which cancelled most of the
 * position loop's speed feedback: a +-5 cm, 24 s limit cycle in position
 * hold and twice the model's braking lean after a push.
 *
 * Units: ax in raw counts at +-2 g (16384 LSB per g), encoder counts as the
 * sum left + right (x = sum / 2 / cpr * 2 pi r). Integer arithmetic per
 * step (flash and cycles are short on the AVR); floats only in the scale.
 */
#ifndef ACCEL_COMP_H
#define ACCEL_COMP_H

#include <stdint.h>

#define ACCOMP_SHIFT 4             /* low-pass alpha = 2^-ACCOMP_SHIFT per step */
#define ACCOMP_D2_MAX 64           /* |second difference| clamp, counts/step^2 (far beyond physics) */
#define ACCOMP_LSB_PER_G 16384.0f  /* ACCEL_CONFIG AFS_SEL = 0 */
#define ACCOMP_G_MPS2 9.80665f
#define ACCOMP_DEG_PER_LSB (57.2957795f / ACCOMP_LSB_PER_G) /* small-angle: 1 count of ax */

typedef struct {
    int32_t sum_prev;  /* encoder sum at the previous step */
    int32_t dsum_prev; /* its change over the previous step */
    uint8_t primed;    /* steps seen since the reset, up to 2 */
    int32_t lsb_per_d2; /* accelerometer counts per (encoder count per step^2) */
    int32_t acc16;     /* low-passed rim acceleration in accelerometer counts, times 16 */
} accomp_t;

/* Forget the history (the next two steps only prime it); keeps the scale. */
void accomp_reset(accomp_t *c);

/*
 * Scale: metres of rim travel per count of the encoder sum (pi r / cpr) and
 * the step rate 1/dt (1/s).
 */
void accomp_set_scale(accomp_t *c, float m_per_count, float inv_dt);

/*
 * One step: the encoder sum now; returns the low-passed rim acceleration in
 * accelerometer counts (16384 per g), saturated to int16; 0 while priming.
 * Call once per control period.
 */
int16_t accomp_step(accomp_t *c, int32_t enc_sum);

#endif
