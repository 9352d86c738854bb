/*
 * drive.c - see drive.h.
 */
#include "drive.h"

#include <stddef.h>
#include <string.h>

#include "fastmath.h"
#include "lqr.h"

/* x >> n rounded toward -inf for negative x too, without relying on the compiler's right
 * shift of negative numbers (implementation-defined in C99); a shift, not a division (an
 * int32 division is a ~600-cycle library call on the AVR). A macro so that n is a
 * constant at every use: a variable int32 shift is a loop on the AVR. x must be an int32
 * expression without side effects (it is evaluated twice). */
#define ASR(x, n) ((x) < 0 ? ~(~(x) >> (n)) : (x) >> (n))

/* The small helpers are inlined by force: -Os (and -mcall-prologues) would make each a
 * call with a register-saving prologue, which costs more than their work in the loop. */
#ifdef __GNUC__
#define DRIVE_INLINE static inline __attribute__((always_inline))
#else
#define DRIVE_INLINE static inline
#endif

DRIVE_INLINE int16_t clamp16(int32_t v, int16_t lim)
{
    return (int16_t)(v > lim ? lim : v < -lim ? -lim : v);
}

/* A float in 1/64 duty steps to an integer: anything beyond +-2^20 is clipped to full duty
 * anyway, and the bound keeps the conversion defined whatever the parameters. The bound is
 * tested on the IEEE bits (~10 cycles; two float compares would be ~150 on the AVR). */
DRIVE_INLINE int32_t to_i32(float v)
{
    if (fm_abs_gt(v, 1048576.0f)) {
        return (fm_bits(v) & 0x80000000UL) ? -1048576L : 1048576L; /* NaN cannot reach here */
    }
    return (int32_t)v;
}

/* The eight f32 motor fields are consecutive in proto_params_t (PARAMS order). */
typedef char drive_motor_fields_check[(offsetof(proto_params_t, drive_drop_v) -
                                       offsetof(proto_params_t, motor_r_ohm) ==
                                       7u * sizeof(float))
                                          ? 1
                                          : -1];

void drive_init(drive_t *d)
{
    memset(d, 0, sizeof *d);
}

void drive_derive(drive_t *d, const proto_params_t *p, float dt_s)
{
    /* Most parameter sets change gains only: then nothing here changes, and the ~5,000
     * cycles (five divisions) stay out of the iteration that applies the set. */
    drive_inputs_t in;
    memset(&in, 0, sizeof in); /* compared as bytes: no stray padding */
    in.u_max = p->u_max;
    in.wheel_radius_m = p->wheel_radius_m;
    in.dt_s = dt_s;
    memcpy(in.motor, &p->motor_r_ohm, sizeof in.motor);
    in.enc_cpr = p->enc_cpr;
    in.drive_mode = p->drive_mode;
    if (d->derived && memcmp(&in, &d->inputs, sizeof in) == 0) {
        return;
    }
    d->inputs = in;
    d->derived = 1;
    d->mode = (uint8_t)p->drive_mode;
    d->u_max_bits = fm_bits(p->u_max);
    d->duty64_per_n = (float)DRIVE_FULL64 / p->u_max;
    const float inv_kt = 1.0f / p->motor_kt_nm_per_a;
    /* i per N of u: tau = u r / 2 per wheel, then through the gearbox and k_t; times R_a. */
    d->u_to_v = p->motor_r_ohm * p->wheel_radius_m * 0.5f * inv_kt / (p->gear_ratio * p->gear_eff);
    d->fric_v = p->motor_r_ohm * p->motor_friction_nm * inv_kt;
    /* A stuck wheel gets the full compensation from |u| = u_fric = 2 T_c G eta / r on, the
     * force both wheels' friction is worth (see fric_dir): s_u = 64 u / u_fric. In battery()
     * s_u_q16 = 64 * 2^16 / (u_fric u_to_v k) with k = 16320 / vm, and u_fric u_to_v is
     * R_a T_c / k_t = fric_v: s_u_q16 = s_u_per_vm vm. */
    d->s_u_per_vm = d->fric_v > 0.0f ? 64.0f * 65536.0f / ((float)DRIVE_FULL64 * d->fric_v) : 0.0f;
    /* omega_rel = counts per tick * 2 pi / (cpr dt); the motor turns G times as fast. */
    d->bemf_v_per_q8 = p->motor_kt_nm_per_a * p->gear_ratio * (2.0f * FM_PI_F) /
                       ((float)p->enc_cpr * dt_s * 256.0f) * 4096.0f; /* see battery() */
    d->batt_v_per_q6 = p->batt_divider * (DRIVE_ADC_VREF_V / DRIVE_ADC_COUNTS / 64.0f);
    d->batt_v_param = p->batt_v;
    d->drop_v = p->drive_drop_v;
    d->batt_n = 0; /* the battery factors follow at the next drive_sense */
}

/* The factors that depend on the battery voltage: one division, every DRIVE_BATT_EVERY. */
static void battery(drive_t *d)
{
    float vb = (float)d->batt_q6 * d->batt_v_per_q6;
    if (vb < DRIVE_BATT_MIN_V) {
        /* no divider (batt_divider = 0), or a floating pin / no battery: the parameter */
        vb = d->batt_v_param;
    }
    const float mv = vb * 1000.0f;
    d->batt_mv = mv > 65535.0f ? 65535u : (uint16_t)mv;
    if (d->mode == 0u) {
        return; /* the force source uses none of the rest */
    }
    float vm = vb - d->drop_v;
    if (vm < DRIVE_VM_MIN_V) {
        vm = DRIVE_VM_MIN_V;
    }
    const float k = (float)DRIVE_FULL64 / vm; /* 1/64 duty steps per volt at the motor */
    d->u64_per_n = d->u_to_v * k;
    /* s_u = 64 u / u_fric from common64 = u u64_per_n, as an integer product (Q16); see
     * drive_derive, no second division */
    /* held at 65535: s_u is then full from |common64| = 64 on (one duty step), as it would
     * be within a fraction of a step with the exact gain */
    const float su = d->s_u_per_vm * vm;
    d->s_u_q16 = su > 65535.0f ? 65535u : (uint16_t)su;
    /* per 1/16 count per tick, Q8: the integer product in wheel() stays inside int32 for
     * |speed| <= 2047 counts a tick; a gain beyond 65535 (one count per tick worth a quarter
     * of the duty: an encoder far too coarse for a back-EMF term) is held there */
    const float g = d->bemf_v_per_q8 * k;
    d->bemf64_q8 = g > 65535.0f ? 65535u : (uint16_t)g;
    const float f = d->fric_v * k;
    /* unsigned: 16320 * 4 is beyond the AVR's 16-bit int */
    d->fric64_x4 = (uint16_t)((uint16_t)(f > (float)DRIVE_FULL64 ? DRIVE_FULL64 : (int16_t)f) * 4u);
}

void drive_sense(drive_t *d, int32_t enc_left, int32_t enc_right, uint8_t dead, uint16_t adc1)
{
    if (!d->primed) {
        d->primed = 1;
        d->enc_prev_left = enc_left;
        d->enc_prev_right = enc_right;
        d->batt_q6 = (uint16_t)((adc1 & 0x3FFu) << 6);
    }
    /*
     * Wheel speed for the back-EMF. One count per tick is 2.1 rad/s at 1496 counts per
     * revolution and 500 Hz, 0.76 V of back-EMF, 8 % of the duty at 9.3 V: the raw count
     * difference would put that as a square wave on the duty. A first-order low-pass with
     * alpha = 1/4 (time constant ~3.5 ticks, 7 ms; the wheel's mechanical time constant is
     * ~10x longer) leaves ~0.07 count rms of the quantisation (0.05 V), at a lag of 3 ticks
     * (6 ms) of the wheel's speed. Fixed point, 1/256 count.
     */
    int32_t dl = enc_left - d->enc_prev_left, dr = enc_right - d->enc_prev_right;
    d->enc_prev_left = enc_left;
    d->enc_prev_right = enc_right;
    if (d->mode == 0u) {
        /* The force source needs no speed: the loop's time goes elsewhere. A switch to the
         * DC drive starts the filter from 0 (it settles within ~10 ms). */
        d->speed_q8_left = d->speed_q8_right = 0;
    } else {
        if (dead & 1u) {
            dl = (dead & 2u) ? 0 : dr; /* the wheels turn together while balancing straight */
        }
        if (dead & 2u) {
            dr = (dead & 1u) ? 0 : dl;
        }
        /* |difference| <= 2047 counts per tick (1,400 rad/s at 1496 counts per revolution)
         * keeps the back-EMF product in wheel() inside int32. */
        const int32_t el = (int32_t)clamp16(dl, 2047) * 256 - d->speed_q8_left + 2; /* round */
        const int32_t er = (int32_t)clamp16(dr, 2047) * 256 - d->speed_q8_right + 2;
        d->speed_q8_left += ASR(el, 2);
        d->speed_q8_right += ASR(er, 2);
    }
    /* Battery: alpha = 1/8 (16 ms) takes the PWM ripple and the ADC noise off, and still
     * follows the sag under the motors' current within a few tens of ms. */
    const int32_t eb = (int32_t)(adc1 & 0x3FFu) * 64 - d->batt_q6;
    d->batt_q6 = (uint16_t)(d->batt_q6 + ASR(eb, 3));
    if (d->batt_n == 0u) {
        d->batt_n = DRIVE_BATT_EVERY;
        battery(d);
    }
    d->batt_n--;
}

/*
 * Direction of the friction compensation, in 1/64 (-64..64). Coulomb friction opposes
 * the motor's rotation: a turning wheel gets the compensation in its direction of turning,
 * whatever torque is wanted (braking a wheel that turns forward, friction helps, and a
 * compensation in the wanted torque's direction would brake twice as hard: 2 T_c, ~2.8 N
 * of u on the paper's robot). A stuck wheel (|speed| below ~1 count per tick, where the
 * filtered speed is mostly quantisation) gets it in the wanted torque's direction, to break
 * it free, ramped in over |u| < u_fric: a hard sign at u = 0 would flip the duty by
 * 2 fric64 whenever u crosses zero, and the balance loop crosses zero all the time, so
 * it would chatter. Between the two, blended by the speed, so nothing jumps.
 */
DRIVE_INLINE int8_t fric_dir(int32_t speed_q8, int8_t s_u)
{
    /* full from 2/3 count per tick (1.4 rad/s at 1496 counts per revolution and 500 Hz);
     * beyond 4 counts a tick it is full anyway: the clamp keeps the rest in 16 bits */
    const int16_t s3 = (int16_t)(clamp16(speed_q8, 1024) * 3);
    const int8_t s_w = (int8_t)clamp16(ASR(s3, 3), 64);
    const uint8_t a = (uint8_t)(s_w < 0 ? -s_w : s_w);
    const int16_t blend = (int16_t)((uint8_t)(64u - a) * s_u); /* |.| <= 64 * 64: one MULSU */
    return (int8_t)(s_w + (int8_t)ASR(blend, 6));
}

/* One wheel: its duty in 1/64 steps, clipped to full (returns 1 when clipped). */
DRIVE_INLINE uint8_t wheel(const drive_t *d, int32_t common64, int32_t speed_q8, int8_t s_u,
                           int16_t *res64, int16_t *duty)
{
    const int32_t s8 = speed_q8 + 8; /* rounded; |speed_q8| <= 2047 * 256 keeps it in int16 */
    const int16_t speed_q4 = (int16_t)ASR(s8, 4);
    /* 16 x 16-bit products, >> 8 by dropping a byte: the friction's gain is held x 4 so that
     * its >> 6 is one too */
    const int32_t bemf = (int32_t)speed_q4 * d->bemf64_q8;
    const int32_t fric = (int32_t)fric_dir(speed_q8, s_u) * d->fric64_x4;
    const int32_t want = common64 + ASR(bemf, 8) + ASR(fric, 8);
    const uint8_t clipped = want > DRIVE_FULL64 || want < -DRIVE_FULL64;
    uint8_t fwd;
    const uint8_t q = lqr_quantise64(clamp16(want, DRIVE_FULL64), res64, &fwd);
    *duty = fwd ? (int16_t)q : (int16_t)-q;
    return clipped;
}

void drive_duty(drive_t *d, float u_sat)
{
    uint8_t clipped;
    if (d->mode == 0u) {
        /* The force source: duty = u / u_max on both wheels, one rounding for both. */
        uint8_t fwd;
        const uint8_t q = lqr_duty(u_sat, d->duty64_per_n, &d->res64_left, &fwd);
        d->duty_left = d->duty_right = fwd ? (int16_t)q : (int16_t)-q;
        clipped = (fm_bits(u_sat) & 0x7FFFFFFFUL) >= d->u_max_bits; /* |u_sat| = u_max */
    } else {
        const int32_t common64 = to_i32(u_sat * d->u64_per_n);
        /* |common64| beyond a full duty is beyond u_fric too on any robot whose friction is
         * worth less than a full duty (else s_u is full anyway): the clamp keeps the 16 x
         * 16-bit product inside int32 (32640 * 65535 < 2^31) */
        const int32_t su = (int32_t)clamp16(common64, 2 * DRIVE_FULL64) * d->s_u_q16;
        const int8_t s_u = (int8_t)clamp16(ASR(su, 16), 64);
        clipped = wheel(d, common64, d->speed_q8_left, s_u, &d->res64_left, &d->duty_left);
        clipped |= wheel(d, common64, d->speed_q8_right, s_u, &d->res64_right, &d->duty_right);
    }
    d->sat = (uint16_t)(d->sat + clipped);
}

void drive_off(drive_t *d)
{
    d->res64_left = d->res64_right = 0;
    d->duty_left = d->duty_right = 0;
}
