/* twi_monitor.c: TWI status recorder (see twi_monitor.h). */
#include "twi_monitor.h"

#include <stdio.h>

#include "avr_twi.h"

static void status_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	twi_monitor_t *m = (twi_monitor_t *)param;
	uint8_t code = (uint8_t)value;
	if (code == 0x08) {
		m->cur.n_codes = 0;
		m->cur.start_cycle = m->avr->cycle;
		m->in_transfer = 1;
	}
	if (!m->in_transfer)
		return;
	if (code == 0x20 || code == 0x30 || code == 0x48)
		m->nacks++;
	if (code == 0xF8) {
		m->cur.end_cycle = m->avr->cycle;
		m->in_transfer = 0;
		m->transfers++;
		int data = 0;
		for (int i = 0; i < m->cur.n_codes; i++)
			data += m->cur.codes[i] == 0x50 || m->cur.codes[i] == 0x58;
		if (data >= 14) {
			m->last_burst = m->cur;
			m->bursts++;
		}
		return;
	}
	if (m->cur.n_codes < TWI_MON_MAX_CODES)
		m->cur.codes[m->cur.n_codes++] = code;
}

void twi_monitor_init(struct avr_t *avr, twi_monitor_t *m, uint32_t i2c_irq_base)
{
	m->avr = avr;
	m->in_transfer = 0;
	m->cur.n_codes = m->last_burst.n_codes = 0;
	m->transfers = m->bursts = m->nacks = 0;
	avr_irq_register_notify(avr_io_getirq(avr, i2c_irq_base, TWI_IRQ_STATUS), status_hook, m);
}

int twi_monitor_format(const twi_monitor_t *m, const twi_transfer_t *t, char *out, int cap)
{
	int n = snprintf(out, (size_t)cap, "\"codes\":\"");
	for (int i = 0; i < t->n_codes && n < cap; i++)
		n += snprintf(out + n, (size_t)(cap - n), "%s%02x", i ? " " : "", t->codes[i]);
	uint64_t cyc = t->end_cycle - t->start_cycle;
	if (n < cap)
		n += snprintf(out + n, (size_t)(cap - n),
			"\",\"cycles\":%llu,\"us\":%.1f,\"transfers\":%u,\"bursts\":%u,\"nacks\":%u",
			(unsigned long long)cyc, (double)cyc * 1e6 / (double)m->avr->frequency,
			m->transfers, m->bursts, m->nacks);
	return n;
}

int twi_monitor_is_expected_burst(const twi_transfer_t *t)
{
	static const uint8_t head[5] = {0x08, 0x18, 0x28, 0x10, 0x40};
	if (t->n_codes != 5 + 14)
		return 0;
	for (int i = 0; i < 5; i++)
		if (t->codes[i] != head[i])
			return 0;
	for (int i = 5; i < 5 + 13; i++)
		if (t->codes[i] != 0x50)
			return 0;
	return t->codes[18] == 0x58;
}
