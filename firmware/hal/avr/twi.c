/*
 * twi.c - interrupt-driven TWI master and the MPU6050 on it.
 *
 * One transaction at a time: START, SLA+W, register, then either one data
 * byte (register write) or REPEATED START, SLA+R and n bytes (ACK all but
 * the last, NACK the last), STOP. Each TWINT runs the ISR once, so the CPU
 * is free between bus events: at 400 kHz a 14-byte burst read takes ~430 us
 * of bus time and ~20 ISR entries.
 *
 * The control tick starts a burst read from ACCEL_XOUT_H (0x3B) every period
 * and the main loop uses it at the next tick, so the read runs while the CPU
 * works on the previous sample. A read still busy at the next tick (the chip
 * holds SCL, does not answer, or the bus is stuck) is abandoned: the TWI is
 * reset and the sample reported as a timeout. Any unexpected status (NACK,
 * arbitration lost, bus error 0x00) ends the transaction with STOP and an
 * error. Nothing here ever waits without a bound.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <string.h>

#include "hal.h"
#include "twi.h"

#define MPU_ADDR 0x68u
#define MPU_SMPLRT_DIV 0x19u
#define MPU_CONFIG 0x1Au
#define MPU_GYRO_CONFIG 0x1Bu
#define MPU_ACCEL_CONFIG 0x1Cu
#define MPU_ACCEL_XOUT_H 0x3Bu
#define MPU_PWR_MGMT_1 0x6Bu
#define MPU_WHO_AM_I 0x75u
#define MPU_BURST_LEN 14u

/* Longest a single set-up transaction may take (a few bytes at 400 kHz is ~100 us). */
#define TWI_SETUP_TIMEOUT_US 2000u

enum { TWI_IDLE = 0, TWI_BUSY, TWI_DONE, TWI_ERROR };
enum { PH_ADDR_W = 0, PH_REG, PH_VALUE, PH_ADDR_R, PH_READ };

static volatile uint8_t twi_state;
static uint8_t twi_phase;
static uint8_t twi_reg;
static uint8_t twi_write; /* 1: write twi_value to twi_reg; 0: read twi_len bytes */
static uint8_t twi_value;
static uint8_t twi_len;
static uint8_t twi_idx;
static uint8_t twi_buf[MPU_BURST_LEN];

/* The burst read driven by the tick. */
static uint8_t imu_auto;       /* the tick starts reads */
static uint8_t imu_started;    /* a read was started at the previous tick */
static uint32_t imu_start_us;  /* when it started */
static volatile uint8_t imu_status = HAL_IMU_NONE;
static uint8_t imu_raw[MPU_BURST_LEN];
static uint32_t imu_t_us;

#define TWCR_GO (_BV(TWINT) | _BV(TWEN) | _BV(TWIE))

static void twi_stop(uint8_t state)
{
    TWCR = _BV(TWINT) | _BV(TWEN) | _BV(TWSTO); /* no TWIE: nothing follows the STOP */
    twi_state = state;
}

ISR(TWI_vect)
{
    switch (TWSR & 0xF8u) {
    case 0x08: /* START sent */
        TWDR = (uint8_t)(MPU_ADDR << 1);
        twi_phase = PH_ADDR_W;
        TWCR = TWCR_GO;
        break;
    case 0x10: /* REPEATED START sent */
        TWDR = (uint8_t)((MPU_ADDR << 1) | 1u);
        twi_phase = PH_ADDR_R;
        TWCR = TWCR_GO;
        break;
    case 0x18: /* SLA+W, ACK */
        TWDR = twi_reg;
        twi_phase = PH_REG;
        TWCR = TWCR_GO;
        break;
    case 0x28: /* data byte sent, ACK */
        if (twi_phase == PH_REG && twi_write) {
            TWDR = twi_value;
            twi_phase = PH_VALUE;
            TWCR = TWCR_GO;
        } else if (twi_phase == PH_REG) {
            TWCR = TWCR_GO | _BV(TWSTA); /* repeated START for the read */
        } else {
            twi_stop(TWI_DONE);
        }
        break;
    case 0x40: /* SLA+R, ACK: ACK the coming byte unless it is the only one */
        twi_phase = PH_READ;
        twi_idx = 0;
        TWCR = twi_len > 1u ? (TWCR_GO | _BV(TWEA)) : TWCR_GO;
        break;
    case 0x50: /* byte received, ACK returned */
        twi_buf[twi_idx++] = TWDR;
        TWCR = (uint8_t)(twi_idx + 1u) < twi_len ? (TWCR_GO | _BV(TWEA)) : TWCR_GO;
        break;
    case 0x58: /* last byte received, NACK returned */
        twi_buf[twi_idx++] = TWDR;
        twi_stop(TWI_DONE);
        break;
    default: /* 0x20/0x30/0x48 NACK, 0x38 arbitration lost, 0x00 bus error */
        twi_stop(TWI_ERROR);
        break;
    }
}

/* Abandon whatever the TWI was doing: disable and re-enable it (frees SDA/SCL). */
static void twi_reset(void)
{
    TWCR = 0;
    TWSR = 0;       /* prescaler 1 */
    TWBR = 12;      /* 400 kHz: 16 MHz / (16 + 2 * 12) */
    TWCR = _BV(TWEN);
    twi_state = TWI_IDLE;
}

static void twi_begin(uint8_t reg, uint8_t write, uint8_t value, uint8_t len)
{
    twi_reg = reg;
    twi_write = write;
    twi_value = value;
    twi_len = len;
    twi_idx = 0;
    twi_state = TWI_BUSY;
    TWCR = TWCR_GO | _BV(TWSTA);
}

void twi_on_tick(uint32_t t_us)
{
    if (!imu_auto) {
        return;
    }
    if (imu_started) {
        if (twi_state == TWI_DONE && twi_idx == MPU_BURST_LEN) {
            memcpy(imu_raw, twi_buf, MPU_BURST_LEN);
            imu_t_us = imu_start_us;
            imu_status = HAL_IMU_OK;
        } else {
            imu_status = HAL_IMU_TIMEOUT; /* still busy a whole period later, or failed */
        }
    }
    if (twi_state == TWI_BUSY || (TWCR & _BV(TWSTO))) {
        twi_reset(); /* a stuck transaction or STOP: start from a clean TWI */
    }
    imu_start_us = t_us;
    imu_started = 1;
    twi_begin(MPU_ACCEL_XOUT_H, 0, 0, MPU_BURST_LEN);
}

/* A set-up transaction with interrupts on, waiting at most TWI_SETUP_TIMEOUT_US. */
static uint8_t twi_blocking(uint8_t reg, uint8_t write, uint8_t value, uint8_t len)
{
    uint32_t t0 = hal_time_us();
    while ((TWCR & _BV(TWSTO)) && hal_time_us() - t0 < TWI_SETUP_TIMEOUT_US) {
    }
    twi_begin(reg, write, value, len);
    t0 = hal_time_us();
    while (twi_state == TWI_BUSY) {
        if (hal_time_us() - t0 >= TWI_SETUP_TIMEOUT_US) {
            twi_reset();
            return HAL_IMU_TIMEOUT;
        }
    }
    return twi_state == TWI_DONE ? HAL_IMU_OK : HAL_IMU_TIMEOUT;
}

static uint8_t mpu_write(uint8_t reg, uint8_t value)
{
    return twi_blocking(reg, 1, value, 0);
}

uint8_t hal_imu_init(void)
{
    imu_auto = 0; /* the tick must not start reads while we talk to the chip */
    imu_started = 0;
    imu_status = HAL_IMU_NONE;
    twi_reset();
    /* The MPU6050 needs ~30 ms after power-up before it answers reliably. */
    const uint32_t t0 = hal_time_us();
    while (hal_time_us() - t0 < 40000u) {
        hal_wdt_kick();
    }
    if (twi_blocking(MPU_WHO_AM_I, 0, 0, 1) != HAL_IMU_OK) {
        return HAL_IMU_TIMEOUT;
    }
    if (twi_buf[0] != 0x68u) { /* MPU6050; an MPU6500/9250 (0x70/0x71) has other scales */
        return HAL_IMU_WHOAMI;
    }
    /* Wake with the X-gyro PLL clock, 1 kHz sample rate, DLPF 3 (~44 Hz), +-250 dps, +-2 g. */
    if (mpu_write(MPU_PWR_MGMT_1, 0x01u) != HAL_IMU_OK || mpu_write(MPU_SMPLRT_DIV, 0x00u) ||
        mpu_write(MPU_CONFIG, 0x03u) || mpu_write(MPU_GYRO_CONFIG, 0x00u) ||
        mpu_write(MPU_ACCEL_CONFIG, 0x00u)) {
        return HAL_IMU_TIMEOUT;
    }
    const uint8_t sreg = SREG;
    cli();
    imu_auto = 1;
    SREG = sreg;
    return HAL_IMU_OK;
}

static int16_t be16(const uint8_t *b)
{
    return (int16_t)(((uint16_t)b[0] << 8) | b[1]);
}

uint8_t hal_imu_take(hal_imu_sample_t *s)
{
    uint8_t raw[MPU_BURST_LEN];
    const uint8_t sreg = SREG;
    cli();
    const uint8_t st = imu_status;
    memcpy(raw, imu_raw, MPU_BURST_LEN);
    s->t_us = imu_t_us;
    /* Taken: the next tick must renew it, unless no read has been started yet (just set up). */
    imu_status = imu_started ? HAL_IMU_TIMEOUT : HAL_IMU_NONE;
    SREG = sreg;
    if (st == HAL_IMU_OK) {
        s->ax = be16(raw + 0);
        s->ay = be16(raw + 2);
        s->az = be16(raw + 4);
        s->temp = be16(raw + 6);
        s->gx = be16(raw + 8);
        s->gy = be16(raw + 10);
        s->gz = be16(raw + 12);
    }
    return st;
}
