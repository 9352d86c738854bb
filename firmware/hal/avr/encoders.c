/*
 * encoders.c - quadrature x4 decoding on pin-change interrupts.
 *
 *   left  A PD2 (PCINT18), B PD4 (PCINT20)   -> PCINT2 vector
 *   right A PD3 (PCINT19), B PC0 (PCINT8)    -> PCINT2 and PCINT1 vectors
 * Every edge of A or B is one count. Forward (+x) is A leading B: with
 * state = A << 1 | B the sequence 00 -> 10 -> 11 -> 01 -> 00 counts up.
 * An impossible jump (both lines changed) counts nothing.
 */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"

/* delta[prev << 2 | now] */
static const int8_t qdec[16] = {
    0, -1, +1, 0,  /* prev 00: ->01 back, ->10 fwd */
    +1, 0, 0, -1,  /* prev 01: ->00 fwd, ->11 back */
    -1, 0, 0, +1,  /* prev 10: ->00 back, ->11 fwd */
    0, +1, -1, 0,  /* prev 11: ->01 fwd, ->10 back */
};

static volatile int32_t enc_left, enc_right;
static uint8_t state_left, state_right;

static uint8_t read_left(void)
{
    const uint8_t d = PIND;
    return (uint8_t)(((d >> PD2) & 1u) << 1 | ((d >> PD4) & 1u));
}

static uint8_t read_right(void)
{
    return (uint8_t)(((PIND >> PD3) & 1u) << 1 | ((PINC >> PC0) & 1u));
}

static void update_right(void)
{
    const uint8_t s = read_right();
    enc_right += qdec[(uint8_t)(state_right << 2 | s)];
    state_right = s;
}

ISR(PCINT2_vect)
{
    const uint8_t s = read_left();
    enc_left += qdec[(uint8_t)(state_left << 2 | s)];
    state_left = s;
    update_right();
}

ISR(PCINT1_vect)
{
    update_right();
}

void hal_enc_init(void)
{
    DDRD &= (uint8_t)~(_BV(PD2) | _BV(PD3) | _BV(PD4));
    DDRC &= (uint8_t)~_BV(PC0);
    PORTD |= _BV(PD2) | _BV(PD3) | _BV(PD4); /* pull-ups for open-collector encoders */
    PORTC |= _BV(PC0);
    state_left = read_left();
    state_right = read_right();
    PCMSK2 = _BV(PCINT18) | _BV(PCINT19) | _BV(PCINT20);
    PCMSK1 = _BV(PCINT8);
    PCIFR = _BV(PCIF1) | _BV(PCIF2);
    PCICR = _BV(PCIE1) | _BV(PCIE2);
}

void hal_enc_read(int32_t *left, int32_t *right)
{
    const uint8_t sreg = SREG;
    cli();
    *left = enc_left;
    *right = enc_right;
    SREG = sreg;
}
