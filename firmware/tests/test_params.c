/*
 * test_params.c - every PARAM_SET rejection reason and the EEPROM image rules.
 */
#include <math.h>
#include <string.h>

#include "check.h"
#include "params.h"
#include "proto_frame.h"

static proto_params_t defaults(void)
{
    proto_params_t p;
    proto_params_defaults(&p);
    return p;
}

/* Set field i (table order) to v through the packed block, as the wire would. */
static void set_field_f32(proto_params_t *p, uint8_t i, float v)
{
    uint8_t b[PROTO_PARAMS_LEN];
    proto_pack_params(p, b);
    uint32_t u;
    memcpy(&u, &v, 4);
    for (int k = 0; k < 4; k++) {
        b[4 * i + k] = (uint8_t)(u >> (8 * k));
    }
    CHECK_EQ_INT(proto_unpack_params(b, sizeof b, p), 0);
}

static void test_defaults_are_the_paper_design(void)
{
    const proto_params_t p = defaults();
    CHECK_NEAR(p.k_phi, 29.6942, 1e-4);
    CHECK_NEAR(p.k_phidot, 4.1158, 1e-5);
    CHECK_NEAR(p.q_phi, 1650.0, 0.0);
    CHECK_NEAR(p.q_phidot, 25.0, 0.0);
    CHECK_NEAR(p.r, 3.0, 0.0);
    CHECK_NEAR(p.kf_q_angle, 0.001, 1e-9);
    CHECK_NEAR(p.kf_q_bias, 0.003, 1e-9);
    CHECK_NEAR(p.kf_r, 1.0, 0.0);
    CHECK_EQ_INT(p.loop_hz, 500);
    uint8_t field = 0;
    CHECK_EQ_INT(params_validate(&p, &p, PROTO_MODE_ARMED, &field), PROTO_PARAM_STATUS_OK);
    CHECK_EQ_INT(field, PROTO_FIELD_NONE);
}

static void test_every_float_field_rejects_nan_inf_and_out_of_bounds(void)
{
    const proto_params_t cur = defaults();
    for (uint8_t i = 0; i < 16; i++) {
        float lo, hi;
        CHECK_EQ_INT(proto_param_bounds(i, &lo, &hi), 0);
        const float bad_finite[] = {nextafterf(lo, -INFINITY), nextafterf(hi, INFINITY)};
        const float not_finite[] = {NAN, INFINITY, -INFINITY};
        for (unsigned k = 0; k < 2; k++) {
            proto_params_t p = cur;
            set_field_f32(&p, i, bad_finite[k]);
            uint8_t field = 0;
            CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                         PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
            CHECK_EQ_INT(field, i);
        }
        for (unsigned k = 0; k < 3; k++) {
            proto_params_t p = cur;
            set_field_f32(&p, i, not_finite[k]);
            uint8_t field = 0;
            CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                         PROTO_PARAM_STATUS_NOT_FINITE);
            CHECK_EQ_INT(field, i);
        }
        /* The bounds themselves are inclusive. */
        proto_params_t p = cur;
        set_field_f32(&p, i, lo);
        uint8_t field = 0;
        CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field), PROTO_PARAM_STATUS_OK);
        set_field_f32(&p, i, hi);
        CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field), PROTO_PARAM_STATUS_OK);
    }
}

static void test_u16_fields_and_first_failure_wins(void)
{
    const proto_params_t cur = defaults();
    uint8_t field = 0;
    proto_params_t p = cur;
    p.loop_hz = 99;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_LOOP_HZ_INDEX);
    p.loop_hz = 1001;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    p = cur;
    p.enc_cpr = 0;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_ENC_CPR_INDEX);
    /* The u16 after the drive's f32 fields: the check walks the mixed layout correctly. */
    p = cur;
    p.drive_mode = 2;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_DRIVE_MODE_INDEX);
    p.drive_mode = 1;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_ARMED, &field), PROTO_PARAM_STATUS_OK);
    p = cur;
    p.motor_kt_nm_per_a = INFINITY;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_NOT_FINITE);
    CHECK_EQ_INT(field, PROTO_PARAM_MOTOR_KT_NM_PER_A_INDEX);
    p = cur;
    p.batt_divider = -0.5f;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_BATT_DIVIDER_INDEX);
    /* Two bad fields: the first in table order is reported. */
    p = cur;
    p.u_max = 0.0f;
    p.q_phi = NAN;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field),
                 PROTO_PARAM_STATUS_NOT_FINITE);
    CHECK_EQ_INT(field, PROTO_PARAM_Q_PHI_INDEX);
}

static void test_loop_hz_change_refused_while_armed(void)
{
    const proto_params_t cur = defaults();
    proto_params_t p = cur;
    p.loop_hz = 250;
    uint8_t field = 0;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_ARMED, &field),
                 PROTO_PARAM_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(field, PROTO_PARAM_LOOP_HZ_INDEX);
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_READY, &field), PROTO_PARAM_STATUS_OK);
    /* Other fields may change while ARMED (live tuning). */
    p = cur;
    p.k_phi = 35.0f;
    CHECK_EQ_INT(params_validate(&p, &cur, PROTO_MODE_ARMED, &field), PROTO_PARAM_STATUS_OK);
}

static void test_image_round_trip(void)
{
    proto_params_t p = defaults();
    p.k_phi = 34.847f;
    p.k_phidot = 4.754f;
    p.r = 2.0f;
    p.loop_hz = 250;
    uint8_t img[PARAMS_IMAGE_LEN];
    params_image_build(&p, img);
    CHECK_EQ_INT(img[0], PARAMS_IMAGE_VERSION);
    CHECK_EQ_INT(img[1], PROTO_PARAMS_LEN);
    CHECK_EQ_INT(proto_crc16(img, sizeof img), 0);
    proto_params_t q;
    CHECK_EQ_INT(params_image_load(img, &q), PROTO_PARAM_SOURCE_EEPROM);
    CHECK_EQ_INT(proto_params_hash(&q), proto_params_hash(&p));
    CHECK_NEAR(q.k_phi, 34.847, 1e-5);
    CHECK_EQ_INT(q.loop_hz, 250);
}

/* The defaults, with the wiring never confirmed: what a robot boots with without an image. */
static void expect_defaults(const uint8_t *img, uint8_t source)
{
    proto_params_t q, d = defaults();
    d.wiring_confirmed = 0;
    memset(&q, 0x5A, sizeof q);
    CHECK_EQ_INT(params_image_load(img, &q), source);
    CHECK_EQ_INT(proto_params_hash(&q), proto_params_hash(&d));
    CHECK_EQ_INT(q.wiring_confirmed, 0);
}

static void test_the_elf_preset_gives_the_defaults_with_the_wiring_confirmed(void)
{
    uint8_t img[PARAMS_IMAGE_LEN];
    memset(img, 0xFF, sizeof img); /* the rest of the EEPROM blank, as simavr leaves it */
    img[0] = PARAMS_PRESET_0;
    img[1] = PARAMS_PRESET_1;
    proto_params_t q, d = defaults();
    memset(&q, 0x5A, sizeof q);
    CHECK_EQ_INT(params_image_load(img, &q), PROTO_PARAM_SOURCE_DEFAULTS);
    CHECK_EQ_INT(proto_params_hash(&q), proto_params_hash(&d));
    CHECK_EQ_INT(q.wiring_confirmed, 1);
    img[1] ^= 0x01u; /* one bit off: not the preset, not an image */
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);
}

static void test_bad_images_give_defaults(void)
{
    proto_params_t p = defaults();
    p.k_phi = 40.0f;
    uint8_t img[PARAMS_IMAGE_LEN];

    memset(img, 0xFF, sizeof img); /* never written */
    expect_defaults(img, PROTO_PARAM_SOURCE_DEFAULTS);

    memset(img, 0x00, sizeof img);
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);

    for (unsigned byte = 0; byte < PARAMS_IMAGE_LEN; byte += 7) { /* one flipped bit anywhere */
        params_image_build(&p, img);
        img[byte] ^= 0x10;
        expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);
    }

    /* An image claiming the older version with today's layout and a valid CRC: corrupt. */
    params_image_build(&p, img);
    img[0] = PARAMS_IMAGE_VERSION - 1u;
    uint16_t crc = proto_crc16(img, PARAMS_IMAGE_LEN - 2u);
    img[PARAMS_IMAGE_LEN - 2u] = (uint8_t)(crc >> 8);
    img[PARAMS_IMAGE_LEN - 1u] = (uint8_t)crc;
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);

    /* What the previous firmware saved: version 1, its 68-byte block, its CRC, then the
     * EEPROM's other bytes (blank). Defaults, with the source saying why. */
    memset(img, 0xFF, sizeof img);
    params_image_build(&p, img);
    memset(img + 72, 0xFF, PARAMS_IMAGE_LEN - 72u);
    img[0] = 1u;
    img[1] = PARAMS_IMAGE_V1_BLOCK;
    crc = proto_crc16(img, 70u);
    img[70] = (uint8_t)(crc >> 8);
    img[71] = (uint8_t)crc;
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_OLD_DEFAULTS);
    img[40] ^= 0x01u; /* the same, damaged */
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);

    /* Version 2: the 102-byte block before the wiring, with a confirmed-looking robot's
     * values. Defaults, unconfirmed: the old firmware never checked the wiring. */
    memset(img, 0xFF, sizeof img);
    params_image_build(&p, img);
    img[0] = 2u;
    img[1] = PARAMS_IMAGE_V2_BLOCK;
    crc = proto_crc16(img, PARAMS_IMAGE_V2_BLOCK + 2u);
    img[PARAMS_IMAGE_V2_BLOCK + 2u] = (uint8_t)(crc >> 8);
    img[PARAMS_IMAGE_V2_BLOCK + 3u] = (uint8_t)crc;
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_OLD_DEFAULTS);
    img[PARAMS_IMAGE_V2_BLOCK] ^= 0x01u;
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);

    /* A consistent image whose values are out of today's bounds. */
    p = defaults();
    p.u_max = 1000.0f;
    params_image_build(&p, img);
    expect_defaults(img, PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS);
}

/* params_check (table-driven, small) gives the generated check's answers on random sets. */
static void test_check_agrees_with_generated(void)
{
    uint32_t x = 2463534242u;
    for (int n = 0; n < 200000; n++) {
        proto_params_t p = defaults();
        uint8_t b[PROTO_PARAMS_LEN];
        proto_pack_params(&p, b);
        for (int k = 0; k < 3; k++) { /* scramble a few bytes */
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            b[(x >> 8) % PROTO_PARAMS_LEN] = (uint8_t)x;
        }
        proto_unpack_params(b, sizeof b, &p);
        uint8_t f1 = 0, f2 = 0;
        const uint8_t s1 = params_check(&p, &f1);
        const uint8_t s2 = proto_params_check(&p, &f2);
        CHECK_EQ_INT(params_hash(&p), proto_params_hash(&p));
        CHECK_EQ_INT(s1, s2);
        CHECK_EQ_INT(f1, f2);
        if (s1 != s2 || f1 != f2) {
            break;
        }
    }
}

static void test_wiring_and_guard_fields_are_bounded(void)
{
    proto_params_t p = defaults();
    uint8_t field = 0;
    p.imu_mount = PROTO_IMU_MOUNT_COUNT - 1u; /* the last mounting */
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OK);
    p.imu_mount = PROTO_IMU_MOUNT_COUNT; /* no such mounting */
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_IMU_MOUNT_INDEX);
    p = defaults();
    p.wiring_reversed = 16u; /* no such bit */
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_WIRING_REVERSED_INDEX);
    p = defaults();
    p.wiring_confirmed = 2u;
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_WIRING_CONFIRMED_INDEX);
    p = defaults();
    p.excite_amp_n = 3.5f; /* beyond the excitation's bound */
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_EXCITE_AMP_N_INDEX);
    p = defaults();
    p.excite_seed = 0u; /* an LFSR stuck at 0 */
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_EXCITE_SEED_INDEX);
    p = defaults();
    p.excite_seed = 65535u;
    p.wheel_speed_max_mps = 0.05f;
    CHECK_EQ_INT(params_check(&p, &field), PROTO_PARAM_STATUS_OUT_OF_BOUNDS);
    CHECK_EQ_INT(field, PROTO_PARAM_WHEEL_SPEED_MAX_MPS_INDEX);
}

static void test_wiring_cannot_change_while_armed(void)
{
    const proto_params_t cur = defaults();
    proto_params_t req = cur;
    uint8_t field = 0;
    req.imu_mount = 4u;
    CHECK_EQ_INT(params_validate(&req, &cur, PROTO_MODE_ARMED, &field),
                 PROTO_PARAM_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(field, PROTO_PARAM_IMU_MOUNT_INDEX);
    CHECK_EQ_INT(params_validate(&req, &cur, PROTO_MODE_READY, &field), PROTO_PARAM_STATUS_OK);
    req = cur;
    req.wiring_reversed = PROTO_WIRING_ENCODER_LEFT;
    CHECK_EQ_INT(params_validate(&req, &cur, PROTO_MODE_ARMED, &field),
                 PROTO_PARAM_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(field, PROTO_PARAM_WIRING_REVERSED_INDEX);
    req.loop_hz = 250u; /* loop_hz comes first in table order */
    CHECK_EQ_INT(params_validate(&req, &cur, PROTO_MODE_ARMED, &field),
                 PROTO_PARAM_STATUS_REFUSED_MODE);
    CHECK_EQ_INT(field, PROTO_PARAM_LOOP_HZ_INDEX);
    /* The confirmation, the guard and the excitation may change mid-balance. */
    req = cur;
    req.wiring_confirmed = 0u;
    req.wheel_speed_max_mps = 1.0f;
    req.excite_amp_n = 0.5f;
    CHECK_EQ_INT(params_validate(&req, &cur, PROTO_MODE_ARMED, &field), PROTO_PARAM_STATUS_OK);
}

int main(void)
{
    test_check_agrees_with_generated();
    test_defaults_are_the_paper_design();
    test_every_float_field_rejects_nan_inf_and_out_of_bounds();
    test_u16_fields_and_first_failure_wins();
    test_loop_hz_change_refused_while_armed();
    test_image_round_trip();
    test_bad_images_give_defaults();
    test_the_elf_preset_gives_the_defaults_with_the_wiring_confirmed();
    test_wiring_and_guard_fields_are_bounded();
    test_wiring_cannot_change_while_armed();
    return check_exit("test_params");
}
