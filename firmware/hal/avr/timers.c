/*
 * timers.c - Timer1 microsecond clock, Timer2 control-loop tick.
 */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "twi.h"
#include "uart.h"

static volatile uint32_t t1_overflows;
static volatile uint8_t tick_count;
static uint8_t tick_seen;

ISR(TIMER1_OVF_vect)
{
    t1_overflows++;
}

void hal_clock_init(void)
{
    TCCR1A = 0;
    TCCR1B = _BV(CS11); /* /8: 0.5 us per count */
    TCNT1 = 0;
    TIFR1 = _BV(TOV1);
    TIMSK1 = _BV(TOIE1);
}

/* Callable with interrupts on or off (the tick ISR uses it). */
uint32_t hal_time_us(void)
{
    const uint8_t sreg = SREG;
    cli();
    uint16_t t = TCNT1;
    uint32_t ovf = t1_overflows;
    /* An overflow that happened since interrupts went off is not counted yet. */
    if ((TIFR1 & _BV(TOV1)) && t < 0x8000u) {
        ovf++;
    }
    SREG = sreg;
    /*
     * counts = ovf * 65536 + t at 0.5 us: us = ovf * 32768 + t / 2 (mod 2^32),
     * i.e. (ovf:t) >> 1 with ovf's bit 16 on top. Written with byte moves and
     * one 32-bit shift: avr-gcc -Os would loop 15 times for ovf << 15.
     */
    const uint32_t counts = (uint32_t)(uint16_t)ovf << 16 | t;
    uint32_t us = counts >> 1;
    if (ovf & 0x10000UL) {
        us |= 0x80000000UL;
    }
    return us;
}

/* The tick: count it and start the next IMU burst read so it overlaps the loop's work. */
ISR(TIMER2_COMPA_vect)
{
    tick_count++;
    twi_on_tick(hal_time_us());
}

uint16_t hal_tick_start(uint16_t loop_hz)
{
    /*
     * CTC: f = F_CPU / (prescaler * (OCR2A + 1)), OCR2A <= 255. The smallest
     * prescaler that fits gives the finest period: /64 from 977 Hz (1 kHz:
     * OCR2A = 249), /256 from 245 Hz (500 Hz: OCR2A = 124, as the hardware
     * contract says), /1024 below (100 Hz: 156 counts = 9984 us). The core
     * takes the returned period as dt, so a rate that is not hit exactly
     * costs nothing but the rate.
     */
    uint16_t presc;
    uint8_t cs;
    if (loop_hz >= 977u) {
        presc = 64u;
        cs = _BV(CS22);
    } else if (loop_hz >= 245u) {
        presc = 256u;
        cs = _BV(CS22) | _BV(CS21);
    } else {
        presc = 1024u;
        cs = _BV(CS22) | _BV(CS21) | _BV(CS20);
        if (loop_hz < 62u) {
            loop_hz = 62u;
        }
    }
    const uint16_t scaled = (uint16_t)(F_CPU / presc / 4u); /* quarter counts per second */
    uint16_t counts = (uint16_t)(((uint32_t)scaled * 4u + loop_hz / 2u) / loop_hz);
    if (counts > 256u) {
        counts = 256u;
    }
    const uint8_t sreg = SREG;
    cli();
    TCCR2B = 0;
    TCCR2A = _BV(WGM21); /* CTC */
    TCNT2 = 0;
    OCR2A = (uint8_t)(counts - 1u);
    TIFR2 = _BV(OCF2A);
    TIMSK2 = _BV(OCIE2A);
    TCCR2B = cs;
    tick_seen = tick_count;
    SREG = sreg;
    /* period = counts * prescaler / 16 MHz in us */
    return (uint16_t)((uint32_t)counts * presc / (F_CPU / 1000000UL));
}

uint16_t hal_tick_wait(uint8_t *late)
{
    uint8_t now = tick_count;
    *late = now != tick_seen; /* already due: the previous iteration overran */
    uart_idle_begin();
    while (now == tick_seen) { /* bounded by the tick itself; the watchdog covers a dead timer */
        uart_idle_send();
        now = tick_count;
    }
    uart_idle_end();
    const uint8_t ticks = (uint8_t)(now - tick_seen);
    tick_seen = now;
    if (ticks > 1u) {
        *late = 1;
    }
    return ticks;
}
