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

/*
 * The interrupts only add to 16-bit counts (an edge costs ~half the cycles
 * of a 32-bit add with its register saves); hal_enc_read folds them into the
 * 32-bit totals every loop iteration, long before 32767 edges can pile up.
 */
static volatile int16_t edges_left, edges_right;
static uint8_t state_left, state_right;
static int32_t total_left, total_right;

#define LEFT_STATE(d) ((uint8_t)((((d) >> PD2) & 1u) << 1 | (((d) >> PD4) & 1u)))
#define RIGHT_STATE(d, c) ((uint8_t)((((d) >> PD3) & 1u) << 1 | (((c) >> PC0) & 1u)))

ISR(PCINT2_vect)
{
    const uint8_t d = PIND;
    const uint8_t c = PINC;
    const uint8_t l = LEFT_STATE(d);
    const uint8_t r = RIGHT_STATE(d, c);
    edges_left += qdec[(uint8_t)(state_left << 2 | l)];
    edges_right += qdec[(uint8_t)(state_right << 2 | r)];
    state_left = l;
    state_right = r;
}

ISR(PCINT1_vect)
{
    const uint8_t r = RIGHT_STATE(PIND, PINC);
    edges_right += qdec[(uint8_t)(state_right << 2 | r)];
    state_right = r;
}

void hal_enc_init(void)
{
    DDRD &= (uint8_t)~(_BV(PD2) | _BV(PD3) | _BV(PD4));
    DDRC &= (uint8_t)~_BV(PC0);
    PORTD |= _BV(PD2) | _BV(PD3) | _BV(PD4); /* pull-ups for open-collector encoders */
    PORTC |= _BV(PC0);
    state_left = LEFT_STATE(PIND);
    state_right = RIGHT_STATE(PIND, PINC);
    PCMSK2 = _BV(PCINT18) | _BV(PCINT19) | _BV(PCINT20);
    PCMSK1 = _BV(PCINT8);
    PCIFR = _BV(PCIF1) | _BV(PCIF2);
    PCICR = _BV(PCIE1) | _BV(PCIE2);
}

void hal_enc_read(int32_t *left, int32_t *right)
{
    const uint8_t sreg = SREG;
    cli();
    const int16_t l = edges_left, r = edges_right;
    edges_left = 0;
    edges_right = 0;
    SREG = sreg;
    total_left += l;
    total_right += r;
    *left = total_left;
    *right = total_right;
}
