/*
 * adc.c - the battery divider on ADC1 (PC1, Arduino A1), one conversion per iteration.
 *
 * AVcc (5 V) is the reference: the divider (firmware/README.md, 30 kOhm over 10 kOhm for a
 * 3S pack) keeps the pin below it. /128 gives the 125 kHz ADC clock the 10-bit result
 * needs (50-200 kHz); a conversion takes 13 ADC clocks, 104 us. No interrupt: each read
 * takes the result of the conversion started by the previous one and starts the next, so
 * the loop never waits and the value is one period old (the drive filters it anyway).
 */
#include <avr/io.h>

#include "hal.h"

static uint16_t batt_last;

void hal_batt_init(void)
{
    ADMUX = _BV(REFS0) | 1u;  /* AVcc reference, right-adjusted, channel 1 */
    DIDR0 = _BV(ADC1D);       /* the pin is analog only: no digital input buffer current */
    ADCSRA = _BV(ADEN) | _BV(ADSC) | _BV(ADPS2) | _BV(ADPS1) | _BV(ADPS0);
}

uint16_t hal_batt_read(void)
{
    if (!(ADCSRA & _BV(ADSC))) {
        batt_last = ADC; /* ADCL then ADCH, as the compiler reads the 16-bit register */
        ADCSRA |= _BV(ADSC);
    }
    return batt_last;
}
