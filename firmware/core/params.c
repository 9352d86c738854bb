/*
 * params.c - see params.h.
 */
#include "params.h"

#include "proto_frame.h"

uint8_t params_validate(const proto_params_t *req, const proto_params_t *cur, uint8_t mode,
                        uint8_t *field)
{
    const uint8_t status = proto_params_check(req, field);
    if (status != PROTO_PARAM_STATUS_OK) {
        return status;
    }
    /* The tick timer and every dt-derived constant change with loop_hz: not mid-balance. */
    if (mode == PROTO_MODE_ARMED && req->loop_hz != cur->loop_hz) {
        *field = PROTO_PARAM_LOOP_HZ_INDEX;
        return PROTO_PARAM_STATUS_REFUSED_MODE;
    }
    *field = PROTO_FIELD_NONE;
    return PROTO_PARAM_STATUS_OK;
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
        proto_params_check(&loaded, &field) == PROTO_PARAM_STATUS_OK) {
        *p = loaded;
        return PROTO_PARAM_SOURCE_EEPROM;
    }
    proto_params_defaults(p);
    return blank ? PROTO_PARAM_SOURCE_DEFAULTS : PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS;
}
