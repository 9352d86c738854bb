/*
 * twi_monitor.h: records what the firmware's TWI master sees.
 *
 * Listens to the TWI status IRQ (every TWSR change) and keeps, per transfer
 * (START 0x08 to STOP, which sets 0xF8), the status codes and the cycles it
 * took. The harness self-test checks the last burst read: status sequence
 * 08 18 28 10 40 50x13 58 and ~430 us for 14 bytes at TWBR = 12, so that a
 * library change cannot bring Debian 1.6's wrong TWI model back.
 */
#ifndef SIM_TWI_MONITOR_H
#define SIM_TWI_MONITOR_H

#include <stdint.h>

#include "sim_avr.h"

#define TWI_MON_MAX_CODES 48

typedef struct twi_transfer_t {
	uint8_t codes[TWI_MON_MAX_CODES];
	int n_codes;
	uint64_t start_cycle, end_cycle;
} twi_transfer_t;

typedef struct twi_monitor_t {
	struct avr_t *avr;
	twi_transfer_t cur, last_burst;
	int in_transfer;
	uint32_t transfers, bursts, nacks;
} twi_monitor_t;

void twi_monitor_init(struct avr_t *avr, twi_monitor_t *m, uint32_t i2c_irq_base);

/* Render a transfer as JSON fields: "codes":"08 18 ...","cycles":N,"us":F. */
int twi_monitor_format(const twi_monitor_t *m, const twi_transfer_t *t, char *out, int cap);

/* 1 when t is the expected 14-byte burst read: 08 18 28 10 40 50x13 58. */
int twi_monitor_is_expected_burst(const twi_transfer_t *t);

#endif
