/*
 * mpu6050.h: a virtual MPU6050 on simavr's TWI bus.
 *
 * Shaped like simavr's examples/parts/i2c_eeprom.c: a struct, init and
 * attach, wired to the AVR only through the TWI IRQs. It answers at its
 * 7-bit address (0x68), keeps a 128-byte register file (WHO_AM_I = 0x68,
 * PWR_MGMT_1 resets to 0x40 = sleep), auto-increments the register pointer,
 * and serves the data registers 0x3B..0x48 (accel, temperature, gyro,
 * big-endian) from a snapshot taken at the start of each read transfer, as
 * the chip's shadow registers do. The samples come from the harness
 * (mpu6050_set_sample), which computes them from the plant. While
 * "disconnected" it no longer acknowledges its address.
 */
#ifndef SIM_MPU6050_H
#define SIM_MPU6050_H

#include <stdint.h>

#include "sim_avr.h"

#define MPU6050_ADDR 0x68
#define MPU_REG_SMPLRT_DIV 0x19
#define MPU_REG_CONFIG 0x1A
#define MPU_REG_GYRO_CONFIG 0x1B
#define MPU_REG_ACCEL_CONFIG 0x1C
#define MPU_REG_ACCEL_XOUT_H 0x3B
#define MPU_REG_PWR_MGMT_1 0x6B
#define MPU_REG_WHO_AM_I 0x75

typedef struct mpu6050_t {
	avr_irq_t *irq;          /* TWI_IRQ_INPUT / TWI_IRQ_OUTPUT, like i2c_eeprom */
	uint8_t addr;            /* 7-bit */
	uint8_t regs[128];
	int16_t sample[7];       /* latest sample: ax ay az temp gx gy gz */
	int selected;            /* addressed since the last START */
	int reading;
	int index;               /* bytes written in this transfer */
	uint8_t reg_ptr;
	int connected;
	uint32_t reads, writes;  /* transfers answered */
} mpu6050_t;

void mpu6050_init(struct avr_t *avr, mpu6050_t *p, uint8_t addr7);

/* Connect to the AVR's TWI (as i2c_eeprom_attach). */
void mpu6050_attach(struct avr_t *avr, mpu6050_t *p, uint32_t i2c_irq_base);

/* New measurement (raw counts in register order). */
void mpu6050_set_sample(mpu6050_t *p, const int16_t raw[7]);

/* 1 while PWR_MGMT_1's SLEEP bit is clear (the chip measures). */
int mpu6050_awake(const mpu6050_t *p);

/* Answer the bus (1) or act as unplugged (0). */
void mpu6050_set_connected(mpu6050_t *p, int connected);

#endif
