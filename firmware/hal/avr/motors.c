/*
 * motors.c - L298 enables on Timer0 PWM, direction on GPIO (hardware contract).
 *
 *   ENA (left)  PD6/OC0A   IN1 PD7, IN2 PB0
 *   ENB (right) PD5/OC0B   IN3 PB1, IN4 PB2
 * forward (+x): IN1 = IN3 = 1, IN2 = IN4 = 0; off: duty 0 and all IN low. Each wheel has
 * its own duty and direction (the drive's back-EMF and friction terms differ per wheel).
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

/* One wheel's direction pins: IN_a high for forward, IN_b for backward, both low for off. */
#define MOTOR_DIR(dir, porta, pina, portb, pinb)                                              \
    do {                                                                                      \
        if ((dir) > 0) {                                                                      \
            (portb) &= (uint8_t)~_BV(pinb);                                                   \
            (porta) |= _BV(pina);                                                             \
        } else if ((dir) < 0) {                                                               \
            (porta) &= (uint8_t)~_BV(pina);                                                   \
            (portb) |= _BV(pinb);                                                             \
        } else {                                                                              \
            (porta) &= (uint8_t)~_BV(pina);                                                   \
            (portb) &= (uint8_t)~_BV(pinb);                                                   \
        }                                                                                     \
    } while (0)

void hal_motors_set(uint8_t on, int16_t duty_left, int16_t duty_right)
{
    if (!on) {
        duty_left = 0;
        duty_right = 0;
    }
    /* A wheel with duty 0 coasts (both IN low), as the whole drive did when off. */
    MOTOR_DIR(duty_left, PORTD, PD7, PORTB, PB0);
    MOTOR_DIR(duty_right, PORTB, PB1, PORTB, PB2);
    OCR0A = (uint8_t)(duty_left < 0 ? -duty_left : duty_left);
    OCR0B = (uint8_t)(duty_right < 0 ? -duty_right : duty_right);
}
