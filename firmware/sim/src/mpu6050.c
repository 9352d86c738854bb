/* mpu6050.c: a virtual MPU6050 TWI slave (see mpu6050.h). */
#include "mpu6050.h"

#include <string.h>

#include "avr_twi.h"

static void reset_registers(mpu6050_t *p)
{
	memset(p->regs, 0, sizeof(p->regs));
	p->regs[MPU_REG_PWR_MGMT_1] = 0x40; /* power-on: SLEEP */
	p->regs[MPU_REG_WHO_AM_I] = 0x68;
}

/* Copy the latest sample into the data registers (the shadow registers the
 * chip reads out during one burst). */
static void latch_sample(mpu6050_t *p)
{
	if (!mpu6050_awake(p))
		return; /* sleeping: the registers keep their last values */
	for (int i = 0; i < 7; i++) {
		uint16_t v = (uint16_t)p->sample[i];
		p->regs[MPU_REG_ACCEL_XOUT_H + 2 * i] = (uint8_t)(v >> 8);
		p->regs[MPU_REG_ACCEL_XOUT_H + 2 * i + 1] = (uint8_t)(v & 0xff);
	}
}

static void write_register(mpu6050_t *p, uint8_t reg, uint8_t v)
{
	if (reg == MPU_REG_WHO_AM_I || (reg >= MPU_REG_ACCEL_XOUT_H && reg <= 0x60))
		return; /* read-only */
	if (reg == MPU_REG_PWR_MGMT_1 && (v & 0x80)) {
		reset_registers(p); /* DEVICE_RESET, self-clearing */
		return;
	}
	p->regs[reg & 0x7f] = v;
}

static void in_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	mpu6050_t *p = (mpu6050_t *)param;
	avr_twi_msg_irq_t v;
	v.u.v = value;

	if (v.u.twi.msg & TWI_COND_STOP) {
		p->selected = 0;
		p->index = 0;
	}
	if (v.u.twi.msg & TWI_COND_START) {
		p->selected = 0;
		p->index = 0;
		if (p->connected && (v.u.twi.addr >> 1) == p->addr) {
			p->selected = 1;
			p->reading = v.u.twi.addr & 1;
			if (p->reading) {
				latch_sample(p);
				p->reads++;
			}
			avr_raise_irq(p->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
		}
	}
	if (!p->selected)
		return;
	if (v.u.twi.msg & TWI_COND_WRITE) {
		/* First byte: the register pointer; then data, auto-incremented. */
		avr_raise_irq(p->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
		if (p->index == 0) {
			p->reg_ptr = v.u.twi.data & 0x7f;
			p->writes++;
		} else {
			write_register(p, p->reg_ptr, v.u.twi.data);
			p->reg_ptr = (p->reg_ptr + 1) & 0x7f;
		}
		p->index++;
	}
	if (v.u.twi.msg & TWI_COND_READ) {
		uint8_t data = p->regs[p->reg_ptr];
		p->reg_ptr = (p->reg_ptr + 1) & 0x7f;
		avr_raise_irq(p->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_READ, v.u.twi.addr, data));
		p->index++;
	}
}

static const char *irq_names[2] = {
	[TWI_IRQ_INPUT] = "8>mpu6050.out",
	[TWI_IRQ_OUTPUT] = "32<mpu6050.in",
};

void mpu6050_init(struct avr_t *avr, mpu6050_t *p, uint8_t addr7)
{
	memset(p, 0, sizeof(*p));
	p->addr = addr7;
	p->connected = 1;
	reset_registers(p);
	p->irq = avr_alloc_irq(&avr->irq_pool, 0, 2, irq_names);
	avr_irq_register_notify(p->irq + TWI_IRQ_OUTPUT, in_hook, p);
}

void mpu6050_attach(struct avr_t *avr, mpu6050_t *p, uint32_t i2c_irq_base)
{
	avr_connect_irq(p->irq + TWI_IRQ_INPUT, avr_io_getirq(avr, i2c_irq_base, TWI_IRQ_INPUT));
	avr_connect_irq(avr_io_getirq(avr, i2c_irq_base, TWI_IRQ_OUTPUT), p->irq + TWI_IRQ_OUTPUT);
}

void mpu6050_set_sample(mpu6050_t *p, const int16_t raw[7])
{
	memcpy(p->sample, raw, sizeof(p->sample));
}

int mpu6050_awake(const mpu6050_t *p)
{
	return !(p->regs[MPU_REG_PWR_MGMT_1] & 0x40);
}

void mpu6050_set_connected(mpu6050_t *p, int connected)
{
	p->connected = connected;
	if (!connected)
		p->selected = 0;
}
