/*
 * params.h - the robot's parameter set: validation and the EEPROM image.
 *
 * The table itself (names, defaults, bounds, order) is generated from
 * protocol/spec.py into proto_gen.h; this module adds the rules that depend
 * on the robot's state and the versioned, CRC-protected EEPROM image.
 *
 * EEPROM image (PARAMS_IMAGE_LEN bytes at PARAMS_EEPROM_ADDR):
 *   [0] PARAMS_IMAGE_VERSION  [1] PROTO_PARAMS_LEN  [2..123] packed PARAMS (LE)
 *   [124..125] CRC-16/CCITT-FALSE over [0..123], big-endian.
 * Version 2 added the drive's parameters (102-byte block), version 3 the wiring, the
 * runaway guard and the excitation (122 bytes); an intact image of version 1 (68-byte
 * block) or 2 loads as the defaults with its own source, EEPROM_OLD_DEFAULTS, so HELLO and
 * the boot event say why.
 *
 * Wiring: a robot that boots without an image of this version (blank, corrupt or old)
 * boots with wiring_confirmed = 0, so ARM is refused until a station has set the wiring
 * (and 1) or the operator overrides it: its leads and IMU were never checked. The
 * exception is the two-byte preset PARAMS_PRESET_0/1 at the image's start, which
 * robot.elf carries in its .eeprom section (hal/avr/eeprom.c): the defaults with the
 * wiring confirmed. simavr loads it with the ELF, so the simulated robot, which is wired
 * as the contract says, arms at once; robot.hex, what is flashed onto a real robot, carries
 * no EEPROM data.
 */
#ifndef PARAMS_H
#define PARAMS_H

#include <stdint.h>

#include "proto_gen.h"

#define PARAMS_IMAGE_VERSION 3u
#define PARAMS_IMAGE_V1_BLOCK 68u  /* version 1's PARAMS block (before the drive's fields) */
#define PARAMS_IMAGE_V2_BLOCK 102u /* version 2's (before the wiring) */
/* The preset: not a version or length any image has, so never mistaken for one. */
#define PARAMS_PRESET_0 0xA5u
#define PARAMS_PRESET_1 0x5Au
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
 * field in table order), or REFUSED_MODE when loop_hz, imu_mount or
 * wiring_reversed would change while ARMED. *field = failing field index,
 * PROTO_FIELD_NONE when OK.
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
 * PROTO_PARAM_SOURCE_EEPROM. The preset gives the defaults and PROTO_PARAM_SOURCE_DEFAULTS;
 * a blank EEPROM (all 0xFF) the same with wiring_confirmed = 0; an intact version 1 or 2
 * image the defaults, wiring_confirmed = 0 and PROTO_PARAM_SOURCE_EEPROM_OLD_DEFAULTS; a
 * bad version, length, CRC or any value out of bounds the defaults, wiring_confirmed = 0
 * and PROTO_PARAM_SOURCE_EEPROM_CORRUPT_DEFAULTS.
 */
uint8_t params_image_load(const uint8_t *img, proto_params_t *p);

#endif
