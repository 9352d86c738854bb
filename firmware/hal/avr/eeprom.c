/*
 * eeprom.c - blocking reads, non-blocking writes (one byte per poll).
 *
 * A byte write takes ~3.4 ms, longer than a loop period: hal_eeprom_poll
 * starts the next byte only when the previous one has finished (EEPE clear)
 * and skips bytes that already hold the value (less wear, faster saves).
 * The whole image is read back at the end.
 */
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "params.h"

/*
 * The ELF's EEPROM contents: the preset that says "the defaults, wiring confirmed"
 * (params.h). simavr loads it with robot.elf, so the simulated robot, which is wired as the
 * contract says, arms without a station having confirmed its wiring; robot.hex, which is
 * what gets flashed, is made without the .eeprom section, so a real robot's EEPROM is never
 * touched by flashing and an unconfigured one boots unconfirmed.
 */
__attribute__((used, section(".eeprom"))) static const uint8_t preset[2] = {PARAMS_PRESET_0,
                                                                              PARAMS_PRESET_1};

static const uint8_t *wr_buf;
static uint16_t wr_addr;
static uint8_t wr_len, wr_idx, wr_active;

void hal_eeprom_read(uint16_t addr, uint8_t *buf, uint8_t len)
{
    eeprom_read_block(buf, (const void *)addr, len);
}

void hal_eeprom_write_start(uint16_t addr, const uint8_t *buf, uint8_t len)
{
    wr_buf = buf;
    wr_addr = addr;
    wr_len = len;
    wr_idx = 0;
    wr_active = 1;
}

uint8_t hal_eeprom_poll(void)
{
    if (!wr_active) {
        return HAL_EEPROM_IDLE;
    }
    if (EECR & _BV(EEPE)) {
        return HAL_EEPROM_BUSY;
    }
    while (wr_idx < wr_len) {
        const uint16_t a = wr_addr + wr_idx;
        const uint8_t v = wr_buf[wr_idx++];
        EEAR = a;
        EECR |= _BV(EERE);
        if (EEDR == v) {
            continue; /* already there */
        }
        EEDR = v;
        const uint8_t sreg = SREG;
        cli(); /* EEMPE then EEPE within four cycles */
        EECR |= _BV(EEMPE);
        EECR |= _BV(EEPE);
        SREG = sreg;
        return HAL_EEPROM_BUSY;
    }
    wr_active = 0;
    for (uint8_t i = 0; i < wr_len; i++) {
        if (eeprom_read_byte((const uint8_t *)(wr_addr + i)) != wr_buf[i]) {
            return HAL_EEPROM_FAILED;
        }
    }
    return HAL_EEPROM_DONE;
}
