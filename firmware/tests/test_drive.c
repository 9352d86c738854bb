/*
 * test_drive.c - the drive's duties against the motor equations it inverts.
 *
 * The reference here is the motor model of the simulator, written out
 * independently of drive.c: per wheel
 *   V_motor = duty (V_batt - V_drop) = R_a i + k_e G omega_rel
 *   wheel torque = (k_t i - T_c sign(omega_motor)) G eta,  u = sum of wheel torques / r
 * (a stuck wheel: static friction takes up to T_c, against the motor's torque).
 * A duty the drive computes, fed back through it, must give the wanted u.
 */
#include <math.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "drive.h"
#include "proto_gen.h"

#define DT_S 0.002f

static proto_params_t defaults(void)
{
    proto_params_t p;
    proto_params_defaults(&p);
    p.drive_mode = 1;
    return p;
}

/* The ADC reading of battery voltage vb through the divider (AVcc = 5 V, 10 bits). */
static uint16_t adc_of(const proto_params_t *p, double vb)
{
    const double counts = vb / p->batt_divider / 5.0 * 1024.0;
    return (uint16_t)(counts > 1023.0 ? 1023.0 : counts + 0.5);
}

/* Steady state: n_per_tick counts a tick on both wheels and the battery at adc for long
 * enough that every filter settled. Returns the encoder count reached. */
static int32_t settle(drive_t *d, int32_t enc, int n_per_tick, uint8_t dead, uint16_t adc)
{
    for (int i = 0; i < 400; i++) {
        enc += n_per_tick;
        drive_sense(d, enc, enc, dead, adc);
    }
    return enc;
}

/* Mean signed duty (-1..1) of the left wheel over many iterations at u (the quantiser's
 * error feedback makes the mean exact to ~1/64 step). */
static double mean_duty(drive_t *d, float u, int side)
{
    long sum = 0;
    const int n = 256;
    for (int i = 0; i < n; i++) {
        drive_duty(d, u);
        sum += side ? d->duty_right : d->duty_left;
    }
    return (double)sum / n / 255.0;
}

/* The reference: force-equivalent u both wheels deliver at this duty and wheel speed. */
static double delivered_u(const proto_params_t *p, double duty, double omega_rel, double vb)
{
    const double g = p->gear_ratio, eta = p->gear_eff, kt = p->motor_kt_nm_per_a;
    const double v = duty * (vb - p->drive_drop_v);
    const double i = (v - kt * g * omega_rel) / p->motor_r_ohm;
    double shaft = kt * i;
    if (omega_rel > 1e-9) {
        shaft -= p->motor_friction_nm;
    } else if (omega_rel < -1e-9) {
        shaft += p->motor_friction_nm;
    } else if (fabs(shaft) <= p->motor_friction_nm) {
        shaft = 0.0; /* stuck: static friction holds it */
    } else {
        shaft -= copysign(p->motor_friction_nm, shaft);
    }
    return 2.0 * shaft * g * eta / p->wheel_radius_m;
}

static double omega_of(const proto_params_t *p, int n_per_tick)
{
    return n_per_tick * 2.0 * M_PI / ((double)p->enc_cpr * DT_S);
}

static void test_inversion_at_speeds_and_batteries(void)
{
    const double batteries[] = {12.6, 11.1, 9.9};
    const int speeds[] = {-6, -2, -1, 1, 3, 8}; /* counts per tick: -25 .. 34 rad/s */
    const float forces[] = {-3.0f, -1.5f, 1.0f, 2.5f, 4.0f};
    for (unsigned b = 0; b < 3; b++) {
        const proto_params_t p = defaults();
        for (unsigned s = 0; s < 6; s++) {
            for (unsigned f = 0; f < 5; f++) {
                drive_t d;
                drive_init(&d);
                drive_derive(&d, &p, DT_S);
                settle(&d, 1000, speeds[s], 0, adc_of(&p, batteries[b]));
                const double duty = mean_duty(&d, forces[f], 0);
                CHECK(fabs(duty) < 1.0);
                const double u = delivered_u(&p, duty, omega_of(&p, speeds[s]), batteries[b]);
                /* within the ADC's 10-bit step (~0.2 %) and the duty's 1/64 step */
                CHECK_NEAR(u, forces[f], 0.02 * fabs(forces[f]) + 0.03);
                CHECK_NEAR(mean_duty(&d, forces[f], 1), duty, 1e-9); /* same speed: same duty */
            }
        }
    }
}

static void test_battery_from_the_divider_or_the_parameter(void)
{
    proto_params_t p = defaults();
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, 0, 0, adc_of(&p, 10.0));
    CHECK_NEAR(d.batt_mv, 10000.0, 25.0); /* 4 x 5 V / 1024 = 20 mV a count */
    /* A lower battery needs a larger duty for the same force. */
    const double at10 = mean_duty(&d, 3.0f, 0);
    settle(&d, 0, 0, 0, adc_of(&p, 12.0));
    CHECK_NEAR(d.batt_mv, 12000.0, 25.0);
    CHECK(mean_duty(&d, 3.0f, 0) < at10);
    /* No divider: batt_v, whatever the pin reads. */
    p.batt_divider = 0.0f;
    p.batt_v = 7.4f;
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, 0, 0, 512);
    CHECK_NEAR(d.batt_mv, 7400.0, 1.0);
    CHECK_NEAR(delivered_u(&p, mean_duty(&d, 4.0f, 0), 0.0, 7.4), 4.0, 0.05);
    /* A divider configured but nothing on the pin (reads ~0 V): batt_v, not a huge duty. */
    p.batt_divider = 4.0f;
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, 0, 0, 3);
    CHECK_NEAR(d.batt_mv, 7400.0, 1.0);
}

static void test_saturation_is_counted(void)
{
    const proto_params_t p = defaults();
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, -12, 0, adc_of(&p, 11.1)); /* rolling backward at 25 rad/s */
    /* Full backward force on top of the back-EMF (-9.2 V): more than the battery gives. */
    drive_duty(&d, -10.0f);
    CHECK_EQ_INT(d.duty_left, -255);
    CHECK_EQ_INT(d.duty_right, -255);
    CHECK_EQ_INT(d.sat, 1);
    drive_duty(&d, -10.0f);
    CHECK_EQ_INT(d.sat, 2);
    /* Forward force at that speed brakes: a backward voltage below the back-EMF, in reach. */
    drive_duty(&d, 10.0f);
    CHECK(d.duty_left < 0 && d.duty_left > -255);
    CHECK_EQ_INT(d.sat, 2);
    /* A small force is within reach: not counted. */
    settle(&d, 0, 0, 0, adc_of(&p, 11.1));
    drive_duty(&d, 0.5f);
    CHECK(abs(d.duty_left) < 255);
    CHECK_EQ_INT(d.sat, 2);
    drive_duty(&d, -10.0f);
    CHECK(d.duty_left > -255); /* u_max from standstill: ~-0.77 duty on this robot */
    CHECK_EQ_INT(d.sat, 2);
}

static void test_friction_compensation(void)
{
    const proto_params_t p = defaults();
    const double vb = 11.1;
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    const double u_fric = 2.0 * p.motor_friction_nm * p.gear_ratio * p.gear_eff /
                          p.wheel_radius_m; /* 2.82 N */
    /* Standing still: above u_fric the full compensation breaks the wheel free and u is
     * delivered; below it the compensation ramps in, and it is continuous through 0. */
    settle(&d, 0, 0, 0, adc_of(&p, vb));
    CHECK_NEAR(delivered_u(&p, mean_duty(&d, 4.0f, 0), 0.0, vb), 4.0, 0.1);
    CHECK_NEAR(delivered_u(&p, mean_duty(&d, -3.0f, 0), 0.0, vb), -3.0, 0.1);
    double prev = -2.0;
    for (int i = -400; i <= 400; i++) {
        const float u = (float)i * 0.01f;
        const double duty = mean_duty(&d, u, 0);
        CHECK(duty >= prev - 1e-9);                /* monotonic in u */
        CHECK(fabs(duty - prev) < 0.02 || i == -400); /* no step anywhere, 0 included */
        prev = duty;
    }
    CHECK_NEAR(mean_duty(&d, 0.0f, 0), 0.0, 1e-9);
    /* Half of u_fric at standstill: the compensation is half on. */
    const double half = mean_duty(&d, (float)(u_fric / 2.0), 0);
    const double no_comp = u_fric / 2.0 * p.wheel_radius_m / 2.0 / (p.gear_ratio * p.gear_eff) /
                           p.motor_kt_nm_per_a * p.motor_r_ohm / (vb - p.drive_drop_v);
    const double full = p.motor_friction_nm / p.motor_kt_nm_per_a * p.motor_r_ohm /
                        (vb - p.drive_drop_v);
    CHECK_NEAR(half, no_comp + 0.5 * full, 0.01);
    /* Turning forward and braking: the compensation follows the rotation, not the torque,
     * so the brake is what was asked (the inversion test covers it; here the sign). */
    settle(&d, 0, 3, 0, adc_of(&p, vb));
    const double brake = mean_duty(&d, -1.0f, 0);
    CHECK_NEAR(delivered_u(&p, brake, omega_of(&p, 3), vb), -1.0, 0.05);
    /* No friction parameter: no compensation, the pure inversion. */
    proto_params_t q = p;
    q.motor_friction_nm = 0.0f;
    drive_derive(&d, &q, DT_S);
    settle(&d, 0, 0, 0, adc_of(&q, vb));
    CHECK_NEAR(mean_duty(&d, 1.0f, 0), 1.0 * q.wheel_radius_m / 2.0 / (q.gear_ratio * q.gear_eff) /
                                           q.motor_kt_nm_per_a * q.motor_r_ohm / (vb - q.drive_drop_v),
               0.002);
}

static void test_speed_filter_smooths_the_count_quantisation(void)
{
    const proto_params_t p = defaults();
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    /* 1.5 counts a tick arrive as 1, 2, 1, 2, ...: the raw difference would swing the
     * back-EMF term by 0.76 V (8 % duty); the filtered one holds it within ~1/6 of that. */
    int32_t enc = 0;
    for (int i = 0; i < 400; i++) {
        enc += 1 + (i & 1);
        drive_sense(&d, enc, enc, 0, adc_of(&p, 11.1));
    }
    double lo = 1e9, hi = -1e9;
    for (int i = 0; i < 64; i++) {
        enc += 1 + (i & 1);
        drive_sense(&d, enc, enc, 0, adc_of(&p, 11.1));
        drive_duty(&d, 0.0f);
        const double v = (double)d.speed_q8_left / 256.0;
        lo = v < lo ? v : lo;
        hi = v > hi ? v : hi;
    }
    CHECK(lo > 1.4 && hi < 1.6);
    CHECK(hi - lo < 0.15); /* the low-pass at the Nyquist rate: alpha / (2 - alpha) = 1/7 */
}

static void test_encoder_fallback(void)
{
    const proto_params_t p = defaults();
    const uint16_t adc = adc_of(&p, 11.1);
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, 0, 0, adc);
    const double still = mean_duty(&d, 2.0f, 0);
    /* Left dead (its count frozen), right turning at 4 counts a tick: the left wheel uses
     * the right's speed, so both get the same back-EMF term. */
    int32_t right = 0;
    for (int i = 0; i < 400; i++) {
        right += 4;
        drive_sense(&d, 0, right, 1u, adc);
    }
    CHECK_EQ_INT(d.speed_q8_left, d.speed_q8_right);
    CHECK_NEAR(d.speed_q8_right / 256.0, 4.0, 0.02);
    CHECK_NEAR(mean_duty(&d, 2.0f, 0), mean_duty(&d, 2.0f, 1), 1e-9);
    CHECK_NEAR(delivered_u(&p, mean_duty(&d, 2.0f, 0), omega_of(&p, 4), 11.1), 2.0, 0.05);
    /* Both dead: no speed is known; the back-EMF term decays to 0 within a few ticks
     * (the filter's time constant), and the drive is the standstill drive. */
    for (int i = 0; i < 30; i++) {
        right += 4;
        drive_sense(&d, 0, right, 3u, adc);
    }
    CHECK(abs(d.speed_q8_left) <= 2 && abs(d.speed_q8_right) <= 2); /* the rounding: 1/128 */
    CHECK_NEAR(mean_duty(&d, 2.0f, 0), still, 1e-3);
}

static void test_mode_0_is_the_force_source(void)
{
    proto_params_t p = defaults();
    p.drive_mode = 0;
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, 7, 0, adc_of(&p, 9.9)); /* speed and battery change nothing */
    for (int i = -100; i <= 100; i++) {
        const float u = (float)i * 0.1f;
        drive_off(&d);
        drive_duty(&d, u);
        CHECK_EQ_INT(d.duty_left, (int)lrint((double)u * 25.5 + (i >= 0 ? 1e-9 : -1e-9)));
        CHECK_EQ_INT(d.duty_right, d.duty_left);
    }
    CHECK_EQ_INT(d.sat, 2); /* +-10 N = u_max: clipped */
    CHECK_NEAR(mean_duty(&d, 0.01f, 0), 0.01 / 10.0, 1e-3); /* error feedback below a step */
}

static void test_off_forgets_the_rounding(void)
{
    const proto_params_t p = defaults();
    drive_t d;
    drive_init(&d);
    drive_derive(&d, &p, DT_S);
    settle(&d, 0, 0, 0, adc_of(&p, 11.1));
    drive_duty(&d, 0.37f);
    drive_off(&d);
    CHECK_EQ_INT(d.duty_left, 0);
    CHECK_EQ_INT(d.duty_right, 0);
    CHECK_EQ_INT(d.res64_left, 0);
    CHECK_EQ_INT(d.res64_right, 0);
}

int main(void)
{
    test_inversion_at_speeds_and_batteries();
    test_battery_from_the_divider_or_the_parameter();
    test_saturation_is_counted();
    test_friction_compensation();
    test_speed_filter_smooths_the_count_quantisation();
    test_encoder_fallback();
    test_mode_0_is_the_force_source();
    test_off_forgets_the_rounding();
    return check_exit("test_drive");
}
