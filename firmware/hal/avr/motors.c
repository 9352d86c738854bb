/*
 * motors.c - L298 enables on Timer0 PWM, direction on GPIO (hardware contract).
 *
 *   ENA (left)  PD6/OC0A   IN1 PD7, IN2 PB0
 *   ENB (right) PD5/OC0B   IN3 PB1, IN4 PB2
 * forward (+x): IN1 = IN3 = 1, IN2 = IN4 = 0; off: duty 0 and all IN low.
 */
#include <avr/io.h>

#include "hal.h"

void hal_motors_init(void)
{
    OCR0A = 0;
    OCR0B = 0;
    PORTD &= (uint8_t)~(_BV(PD5) | _BV(PD6) | _BV(PD7));
    PORTB &= (uint8_t)~(_BV(PB0) | _BV(PB1) | _BV(PB2));
    DDRD |= _BV(PD5) | _BV(PD6) | _BV(PD7);
    DDRB |= _BV(PB0) | _BV(PB1) | _BV(PB2);
    /* Fast PWM (mode 3), non-inverting on OC0A and OC0B, /8: 16 MHz / 8 / 256 = 7.8 kHz. */
    TCCR0A = _BV(COM0A1) | _BV(COM0B1) | _BV(WGM01) | _BV(WGM00);
    TCCR0B = _BV(CS01);
}

void hal_motors_set(uint8_t on, uint8_t duty, uint8_t forward)
{
    if (!on || duty == 0u) {
        OCR0A = 0;
        OCR0B = 0;
        PORTD &= (uint8_t)~_BV(PD7);
        PORTB &= (uint8_t)~(_BV(PB0) | _BV(PB1) | _BV(PB2));
        return;
    }
    if (forward) {
        PORTB &= (uint8_t)~(_BV(PB0) | _BV(PB2));
        PORTD |= _BV(PD7);
        PORTB |= _BV(PB1);
    } else {
        PORTD &= (uint8_t)~_BV(PD7);
        PORTB &= (uint8_t)~_BV(PB1);
        PORTB |= _BV(PB0) | _BV(PB2);
    }
    OCR0A = duty;
    OCR0B = duty;
}
