/*
 * params.h - the robot's parameter set: validation and the EEPROM image.
 *
 * The table itself (names, defaults, bounds, order) is generated from
 * protocol/spec.py into proto_gen.h; this module adds the rules that depend
 * on the robot's state and the versioned, CRC-protected EEPROM image.
 *
 * EEPROM image (PARAMS_IMAGE_LEN bytes at PARAMS_EEPROM_ADDR):
 *   [0] PARAMS_IMAGE_VERSION  [1] PROTO_PARAMS_LEN  [2..103] packed PARAMS (LE)
 *   [104..105] CRC-16/CCITT-FALSE over [0..103], big-endian.
 * Version 2 added the drive's parameters (102-byte block); a version 1 image (68 bytes,
 * no motor constants) loads as the defaults with its own source, EEPROM_OLD_DEFAULTS, so
 * HELLO and the boot event say why.
 */
#ifndef PARAMS_H
#define PARAMS_H

#include <stdint.h>

#include "proto_gen.h"

#define PARAMS_IMAGE_VERSION 2u
#define PARAMS_IMAGE_V1_BLOCK 68u /* version 1's PARAMS block (before the drive's fields) */
#define PARAMS_IMAGE_LEN (2u + PROTO_PARAMS_LEN + 2u)
#define PARAMS_EEPROM_ADDR 0u

/*
 * Bounds only: PROTO_PARAM_STATUS_OK, or NOT_FINITE / OUT_OF_BOUNDS with
 * *field = the first failing field in table order (PROTO_FIELD_NONE if OK).
 * Same contract as the generated proto_params_check, in less flash.
 */
uint8_t params_check(const proto_params_t *p, uint8_t *field);

/*
 * Check a requested set against the bounds and the robot's mode.
 * Returns PROTO_PARAM_STATUS_OK, NOT_FINITE or OUT_OF_BOUNDS (first failing
 * field in table order), or REFUSED_MODE when loop_hz would change while
 * ARMED. *field = failing field index, PROTO_FIELD_NONE when OK.
 */
uint8_t params_validate(const proto_params_t *req, const proto_params_t *cur, uint8_t mode,
                        uint8_t *field);

/*
 * FNV-1a (offset 2166136261, prime 16777619) over the packed PARAMS block:
 * the contract's parameter hash, equal to proto_params_hash (host-tested),
 * as one loop over the packed bytes (a third of the generated one's flash).
 */
uint32_t params_hash(const proto_params_t *p);

/* Serialise p into img[PARAMS_IMAGE_LEN]. */
void params_image_build(const proto_params_t *p, uint8_t *img);

/*
 * Parse an image read from EEPROM. On success *p holds it and the result is
 * PROTO_PARAM_SOURCE_EEPROM. A blank EEPROM (all 0xFF) gives the defaults and
 * PROTO_PARAM_SOURCE_DEFAULTS; an intact version 1 image the defaults and
 * PROTO_PARAM_SOURCE_EEPROM_OLD_DEFAULTS; a bad version, length, CRC or any value out of
 * bounds the defaults and PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS.
 */
uint8_t params_image_load(const uint8_t *img, proto_params_t *p);

#endif
