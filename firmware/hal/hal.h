/*
 * hal.h - the only interface to the ATmega328P's registers (hal/avr/).
 *
 * Pins, timers and scales follow the hardware contract (firmware/README.md):
 * Timer2 CTC = control tick, Timer1 /8 free-running = microsecond clock,
 * Timer0 fast PWM = L298 enables, TWI 400 kHz = MPU6050, USART0 1 Mbaud, ADC1 = battery.
 * Every wait in here is bounded; the watchdog covers the main loop itself.
 */
#ifndef HAL_H
#define HAL_H

#include <stdint.h>

/* Outcome of an IMU transaction (same values as enum robot_imu_status). */
enum hal_imu_status {
    HAL_IMU_OK = 0,
    HAL_IMU_NONE = 1,    /* no read was due yet */
    HAL_IMU_TIMEOUT = 2, /* did not complete in time, NACK, arbitration or bus error */
    HAL_IMU_WHOAMI = 3   /* answered, but WHO_AM_I != 0x68 */
};

typedef struct {
    int16_t ax, ay, az, temp, gx, gy, gz; /* raw MPU6050 counts */
    uint32_t t_us;                        /* hal_time_us() when the read started */
} hal_imu_sample_t;

/* ---- reset and watchdog ---- */
/* Why the MCU reset (enum proto_reset_cause), captured before main. */
uint8_t hal_reset_cause(void);
void hal_wdt_start(void); /* ~60 ms */
void hal_wdt_kick(void);
/* Motors off, drain TX (bounded), mark SOFTWARE and reset through the watchdog. */
void hal_reboot(void) __attribute__((noreturn));

/* ---- clock and tick ---- */
void hal_clock_init(void);   /* Timer1 /8, overflow-extended */
uint32_t hal_time_us(void);  /* microseconds since reset, wraps after 71.6 min */
/* (Re)program the tick for loop_hz; returns the actual period in microseconds. */
uint16_t hal_tick_start(uint16_t loop_hz);
/*
 * Wait for the next tick. Returns the ticks since the previous call (1 when
 * on time); *late is set when the tick was already due on entry (the last
 * iteration overran its period) or ticks were missed.
 */
uint16_t hal_tick_wait(uint8_t *late);

/* ---- motors (L298) ---- */
void hal_motors_init(void); /* pins low, PWM 0: call first */
/* Signed duties -255..255 per wheel (> 0 toward +x); on = 0 or a duty of 0: enable 0 and
 * that wheel's direction pins low. */
void hal_motors_set(uint8_t on, int16_t duty_left, int16_t duty_right);

/* ---- battery (ADC1 = PC1 = A1, the divider from the motor battery) ---- */
/* AVcc reference, ADC clock 125 kHz (/128); starts the first conversion. */
void hal_batt_init(void);
/*
 * The last finished conversion (0..1023) and the next one started: one conversion per call
 * (~104 us, far inside a period), so the value is one iteration old; never waits.
 */
uint16_t hal_batt_read(void);

/* ---- encoders ---- */
void hal_enc_init(void);
void hal_enc_read(int32_t *left, int32_t *right);

/* ---- UART ---- */
void hal_uart_init(void); /* 1,000,000 baud 8N1, U2X */
uint8_t hal_uart_rx(uint8_t *b); /* 1 when a byte was read */
/* Queue all len bytes or none (1/0); never waits. */
uint8_t hal_uart_tx(const uint8_t *buf, uint8_t len);
uint8_t hal_uart_tx_empty(void);

/* ---- IMU ---- */
/*
 * Set the MPU6050 up (blocking, bounded: ~2 ms per transaction at most):
 * WHO_AM_I, PWR_MGMT_1, SMPLRT_DIV, CONFIG, GYRO_CONFIG, ACCEL_CONFIG. On OK
 * the tick starts a 14-byte burst read from 0x3B every period.
 */
uint8_t hal_imu_init(void);
/* The sample the read started at the previous tick produced (status as above). */
uint8_t hal_imu_take(hal_imu_sample_t *s);

/* ---- EEPROM ---- */
void hal_eeprom_read(uint16_t addr, uint8_t *buf, uint8_t len);
/* Start writing buf (kept by pointer: unchanged until DONE/FAILED); hal_eeprom_poll
 * advances it without blocking (one byte per ~3.4 ms, unchanged bytes skipped). */
void hal_eeprom_write_start(uint16_t addr, const uint8_t *buf, uint8_t len);
enum hal_eeprom_status { HAL_EEPROM_IDLE = 0, HAL_EEPROM_BUSY, HAL_EEPROM_DONE, HAL_EEPROM_FAILED };
/* Writes at most one byte per call; DONE/FAILED (read-back check) are reported once. */
uint8_t hal_eeprom_poll(void);

#endif
