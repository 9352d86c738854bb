/*
 * twi.h - internal to hal/avr: the tick hands its timestamp to the TWI engine.
 */
#ifndef TWI_H
#define TWI_H

#include <stdint.h>

/* From the Timer2 ISR (interrupts off): close the previous burst read, start the next. */
void twi_on_tick(uint32_t t_us);

#endif
