/*
 * drive.h - the LQR's force u (N) as the two motors' signed PWM duties.
 *
 * The law's output stays the paper's force-equivalent input u: the total
 * torque of both motors at the wheels divided by the wheel radius r
 * (positive drives toward +x). The drive turns it into each wheel's duty
 * through the motor model the simulator runs (firmware/README.md, "The
 * drive"), per wheel:
 *   wheel torque      tau = u r / 2
 *   motor current     i   = (tau / (G eta) + T_c s) / k_t
 *   motor voltage     V   = R_a i + k_e G omega_rel          (k_e = k_t)
 *   duty              d   = V / (V_batt - V_drop), clipped to [-1, 1]
 * with omega_rel the wheel's speed relative to the body (its encoder's
 * rate, filtered), V_batt from ADC1 through the divider (filtered), or the
 * batt_v parameter when no divider is wired, and s in [-1, 1] the friction
 * compensation's direction (drive.c says how it is chosen).
 *
 * drive_mode 0 is the linear drive of an ideal force source (the paper's
 * cart and the simulator's ideal_force model): d = u / u_max on both wheels.
 *
 * Portable C99, no AVR headers. The per-iteration cost is kept low: the
 * battery-dependent factors (one division) are refreshed every
 * DRIVE_BATT_EVERY iterations; u is converted once (one float multiply), the
 * rest is integer work (duties in 1/64 steps, quantised with error feedback
 * by lqr_quantise64).
 */
#ifndef DRIVE_H
#define DRIVE_H

#include <stdint.h>

#include "proto_gen.h"

/* Full duty in 1/64 steps (64 * 255). */
#define DRIVE_FULL64 16320
/* Iterations between refreshes of the battery-dependent factors (16 ms at 500 Hz). */
#define DRIVE_BATT_EVERY 16u
/* ADC1 reads against AVcc = 5 V, 10 bits. */
#define DRIVE_ADC_VREF_V 5.0f
#define DRIVE_ADC_COUNTS 1024.0f
/* A divider reading below this means none is wired (or no battery): batt_v is used instead. */
#define DRIVE_BATT_MIN_V 3.0f
/* The drive voltage (V_batt - V_drop) never counts as less than this (no division by ~0). */
#define DRIVE_VM_MIN_V 1.0f

/* What drive_derive computes from: the parameters it reads and the period. */
typedef struct {
    float u_max, wheel_radius_m, dt_s;
    float motor[8]; /* motor_r_ohm .. drive_drop_v, in PARAMS order */
    uint16_t enc_cpr, drive_mode;
} drive_inputs_t;

typedef struct {
    drive_inputs_t inputs; /* of the last drive_derive: an unchanged set derives nothing */
    uint8_t derived;
    /* From drive_derive (a parameter or rate change). */
    uint8_t mode;          /* params.drive_mode */
    uint32_t u_max_bits;   /* IEEE bits of u_max: |u_sat| equal to them is saturation (mode 0) */
    float duty64_per_n;    /* mode 0: 64 * 255 / u_max */
    float u_to_v;          /* V per N of u: R_a r / (2 G eta k_t) */
    float fric_v;          /* V of the friction current: R_a T_c / k_t */
    float s_u_per_vm;      /* s_u_q16 per volt at the motor: 64 * 2^16 / (u_fric u_to_v 16320),
                              u_fric = 2 T_c G eta / r, the N of u both wheels' friction is worth */
    float bemf_v_per_q8;   /* V of back-EMF per 1/256 count per tick, k_e G 2 pi / (cpr dt) / 256,
                              times 4096 (the Q8 of bemf64_q8 per 1/16 count) */
    float batt_v_per_q6;   /* V per 1/64 ADC count through the divider; 0: none wired */
    float batt_v_param, drop_v;
    /* From the battery, refreshed every DRIVE_BATT_EVERY iterations. */
    float u64_per_n;       /* 1/64 duty steps per N of u */
    uint16_t bemf64_q8;    /* 1/64 duty steps per 1/16 count per tick of wheel speed, Q8 */
    uint16_t fric64_x4;    /* 1/64 duty steps of the full friction compensation, times 4 */
    uint16_t s_u_q16;      /* the stuck wheel's compensation ramp: 64 / (u_fric u64_per_n), Q16 */
    uint16_t batt_mv;      /* the battery voltage in use, mV (telemetry) */
    uint8_t batt_n;        /* iterations until the next refresh */
    /* Filters. */
    uint16_t batt_q6;      /* ADC1 counts x 64, low-passed (alpha 1/8) */
    uint8_t primed;        /* the filters hold a first sample */
    int32_t enc_prev_left, enc_prev_right;
    int32_t speed_q8_left, speed_q8_right; /* counts per tick x 256, low-passed (alpha 1/4) */
    /* Output. */
    int16_t res64_left, res64_right; /* each wheel's rounding, for the next iteration */
    int16_t duty_left, duty_right;   /* the duties last applied, -255..255 (0: motors off) */
    uint16_t sat;                    /* iterations with a duty clipped to +-1 since ARM (wraps) */
} drive_t;

/* Everything to zero; drive_derive must follow before the first drive_duty. */
void drive_init(drive_t *d);

/* The constants of the motor model from the parameters and the loop period dt_s. */
void drive_derive(drive_t *d, const proto_params_t *p, float dt_s);

/*
 * Every iteration, motors on or off: the wheels' counts (dead: the wheels the
 * encoder watch found dead, bit 0 left, bit 1 right) and the raw ADC1 reading
 * (0..1023) go through their filters. A dead wheel takes the other wheel's
 * speed; with both dead the speeds decay to 0 through the same filter.
 */
void drive_sense(drive_t *d, int32_t enc_left, int32_t enc_right, uint8_t dead, uint16_t adc1);

/*
 * The two duties (-255..255, + forward) for the saturated force u_sat (N), in
 * d->duty_left / d->duty_right; an iteration where a duty had to be clipped
 * to +-1 counts in d->sat.
 */
void drive_duty(drive_t *d, float u_sat);

/* Motors off: duties 0 and the roundings forgotten (the next drive starts clean). */
void drive_off(drive_t *d);

#endif
