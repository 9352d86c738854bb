/*
 * params.c - see params.h.
 */
#include "params.h"

#include <string.h>

#include "proto_frame.h"

/* Bit i set: field i is a u16 on the wire (else f32), from the generated table. */
#define PARAMS_U16_BIT_F32(i) 0ULL
#define PARAMS_U16_BIT_U16(i) (1ULL << (i))
#define PARAMS_U16_BIT(i, name, type, def, lo, hi) | PARAMS_U16_BIT_##type(i)
#define PARAMS_U16_MASK (0ULL PROTO_PARAMS_TABLE(PARAMS_U16_BIT))
typedef char params_count_fits_the_mask[(PROTO_PARAM_COUNT <= 64u) ? 1 : -1];

/*
 * Table-driven check over the packed block: the generated proto_params_check
 * is unrolled (~1.4 KB of AVR flash); this loop with proto_param_bounds gives
 * the same answers (first failing field in table order) in a fraction of it.
 */
uint8_t params_check(const proto_params_t *p, uint8_t *field)
{
    uint8_t b[PROTO_PARAMS_LEN];
    proto_pack_params(p, b);
    const uint8_t *q = b;
    /* Bit 0 of lo: this field. Two 32-bit halves shifted by one a field: no 64-bit shift
     * by a variable count (a library call on the AVR). */
    uint32_t u16_lo = (uint32_t)PARAMS_U16_MASK, u16_hi = (uint32_t)(PARAMS_U16_MASK >> 32);
    for (uint8_t i = 0; i < PROTO_PARAM_COUNT;
         i++, u16_lo = (u16_lo >> 1) | (u16_hi << 31), u16_hi >>= 1) {
        float v, lo, hi;
        if (u16_lo & 1u) {
            v = (float)(uint16_t)(q[0] | (uint16_t)q[1] << 8);
            q += 2;
        } else {
            /* IEEE-754 binary32: exponent all ones (NaN, +-inf) is an integer test on two bytes. */
            if ((q[3] & 0x7Fu) == 0x7Fu && (q[2] & 0x80u)) {
                *field = i;
                return PROTO_PARAM_STATUS_NOT_FINITE;
            }
            const uint32_t u = (uint32_t)q[0] | (uint32_t)q[1] << 8 | (uint32_t)q[2] << 16 |
                               (uint32_t)q[3] << 24;
            memcpy(&v, &u, sizeof v);
            q += 4;
        }
        proto_param_bounds(i, &lo, &hi);
        if (v < lo || v > hi) {
            *field = i;
            return PROTO_PARAM_STATUS_OUT_OF_BOUNDS;
        }
    }
    *field = PROTO_FIELD_NONE;
    return PROTO_PARAM_STATUS_OK;
}

uint8_t params_validate(const proto_params_t *req, const proto_params_t *cur, uint8_t mode,
                        uint8_t *field)
{
    const uint8_t status = params_check(req, field);
    if (status != PROTO_PARAM_STATUS_OK) {
        return status;
    }
    /* The tick timer and every dt-derived constant change with loop_hz, and turning the
     * IMU's axes or a wheel's count or lead round mid-balance is a step in the law's
     * inputs or output: none of them while ARMED (first in table order). */
    if (mode == PROTO_MODE_ARMED) {
        if (req->loop_hz != cur->loop_hz) {
            *field = PROTO_PARAM_LOOP_HZ_INDEX;
            return PROTO_PARAM_STATUS_REFUSED_MODE;
        }
        if (req->imu_mount != cur->imu_mount) {
            *field = PROTO_PARAM_IMU_MOUNT_INDEX;
            return PROTO_PARAM_STATUS_REFUSED_MODE;
        }
        if (req->wiring_reversed != cur->wiring_reversed) {
            *field = PROTO_PARAM_WIRING_REVERSED_INDEX;
            return PROTO_PARAM_STATUS_REFUSED_MODE;
        }
    }
    *field = PROTO_FIELD_NONE;
    return PROTO_PARAM_STATUS_OK;
}

uint32_t params_hash(const proto_params_t *p)
{
    uint8_t b[PROTO_PARAMS_LEN];
    proto_pack_params(p, b);
    uint32_t h = 2166136261UL;
    for (uint8_t i = 0; i < PROTO_PARAMS_LEN; i++) {
        h = (h ^ b[i]) * 16777619UL;
    }
    return h;
}

void params_image_build(const proto_params_t *p, uint8_t *img)
{
    img[0] = PARAMS_IMAGE_VERSION;
    img[1] = PROTO_PARAMS_LEN;
    proto_pack_params(p, img + 2);
    const uint16_t crc = proto_crc16(img, PARAMS_IMAGE_LEN - 2u);
    img[PARAMS_IMAGE_LEN - 2u] = (uint8_t)(crc >> 8);
    img[PARAMS_IMAGE_LEN - 1u] = (uint8_t)(crc & 0xFFu);
}

uint8_t params_image_load(const uint8_t *img, proto_params_t *p)
{
    uint8_t blank = 1;
    for (uint8_t i = 0; i < PARAMS_IMAGE_LEN; i++) {
        if (img[i] != 0xFFu) {
            blank = 0;
            break;
        }
    }
    proto_params_t loaded;
    uint8_t field;
    if (!blank && img[0] == PARAMS_IMAGE_VERSION && img[1] == PROTO_PARAMS_LEN &&
        proto_crc16(img, PARAMS_IMAGE_LEN) == 0u &&
        proto_unpack_params(img + 2, PROTO_PARAMS_LEN, &loaded) == 0 &&
        params_check(&loaded, &field) == PROTO_PARAM_STATUS_OK) {
        *p = loaded;
        return PROTO_PARAM_SOURCE_EEPROM;
    }
    proto_params_defaults(p);
    if (img[0] == PARAMS_PRESET_0 && img[1] == PARAMS_PRESET_1) {
        return PROTO_PARAM_SOURCE_DEFAULTS; /* the ELF's preset: wiring confirmed */
    }
    p->wiring_confirmed = 0; /* nobody has checked this robot's wiring (params.h) */
    if (blank) {
        return PROTO_PARAM_SOURCE_DEFAULTS;
    }
    /* An older firmware's image: version 1 held the 68-byte block, version 2 the 102-byte
     * one, CRC over [0..block + 1]. Their values cannot be kept (the later fields were not
     * in them), but they are not corrupt. */
    const uint8_t old_block = img[0] == 1u   ? PARAMS_IMAGE_V1_BLOCK
                              : img[0] == 2u ? PARAMS_IMAGE_V2_BLOCK
                                             : 0u;
    if (old_block != 0u && img[1] == old_block && proto_crc16(img, old_block + 4u) == 0u) {
        return PROTO_PARAM_SOURCE_EEPROM_OLD_DEFAULTS;
    }
    return PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS;
}
