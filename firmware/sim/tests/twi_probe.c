/*
 * twi_probe.c: the harness's TWI + sensor + motor probe (ATmega328P).
 *
 * Not the robot's firmware: a small ELF that exercises what the simulated
 * robot provides, for the harness's self-tests. Prints over UART0 at
 * 1 Mbaud (U2X, UBRR0 = 1), one text line each:
 *   W <who_am_i hex> err=<n>                   after configuring the MPU6050
 *   P <status codes hex...> cyc=<n> err=<n>    polled 14-byte burst read from 0x3B
 *   I <status codes hex...> cyc=<n> err=<n>    the same, TWI-interrupt driven
 *   D <t_ms> <ax> <ay> <az> <temp> <gx> <gy> <gz>   every 2 ms (Timer2 CTC, 500 Hz);
 *     t_ms counts Timer2 ticks from reset, so it is simulated time.
 * TWBR = PROBE_TWBR (default 12: 400 kHz; twi_probe_100k.elf: 72).
 * cyc = CPU cycles from the START request to the STOP (Timer1 at clk/1).
 * The W, P and I lines repeat every 250 ms (for a reader attached late).
 * Reads on UART0:
 *   "M <signed duty -255..255>\n"  drives both L298 channels (OCR0A/OCR0B + direction
 *                                  pins) as the hardware contract says;
 *   "N <left> <right>\n"           the same per wheel;
 *   "B <duty 0..255>\n"            brakes both (IN1 = IN2 = 1, enable at the duty);
 *   "A\n"                          answers "A <counts>": ADC1 (PC1) against AVcc.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>

#include "avr_mcu_section.h"
AVR_MCU(F_CPU, "atmega328p");

#define MPU 0x68
#define TW_WAIT_MAX 20000u
#ifndef PROBE_TWBR
#define PROBE_TWBR 12 /* 400 kHz */
#endif

static int uart_putchar(char c, FILE *f)
{
	(void)f;
	while (!(UCSR0A & (1 << UDRE0)))
		;
	UDR0 = (uint8_t)c;
	return 0;
}
static FILE uart_out = FDEV_SETUP_STREAM(uart_putchar, NULL, _FDEV_SETUP_WRITE);

static volatile char rx_line[24];
static volatile uint8_t rx_len, rx_ready;

ISR(USART_RX_vect)
{
	char c = (char)UDR0;
	if (rx_ready)
		return;
	if (c == '\n') {
		rx_line[rx_len] = 0;
		rx_ready = 1;
		rx_len = 0;
	} else if (rx_len < sizeof(rx_line) - 1) {
		rx_line[rx_len++] = c;
	}
}

static uint8_t codes[32], n_codes, err;
static volatile uint32_t ticks; /* Timer2 compare matches since reset: 2 ms each */

ISR(TIMER2_COMPA_vect)
{
	ticks++;
}

static uint8_t tw_wait(void)
{
	uint16_t n = 0;
	while (!(TWCR & (1 << TWINT)))
		if (++n > TW_WAIT_MAX) {
			err |= 1;
			return 0;
		}
	uint8_t s = TWSR & 0xF8;
	if (n_codes < sizeof(codes))
		codes[n_codes++] = s;
	return s;
}

static void tw_cmd(uint8_t bits)
{
	TWCR = (uint8_t)((1 << TWINT) | (1 << TWEN) | bits);
}

static void tw_stop(void)
{
	TWCR = (1 << TWINT) | (1 << TWEN) | (1 << TWSTO);
}

static void mpu_write(uint8_t reg, uint8_t v)
{
	tw_cmd(1 << TWSTA);
	tw_wait();
	TWDR = MPU << 1;
	tw_cmd(0);
	if (tw_wait() != 0x18)
		err |= 2;
	TWDR = reg;
	tw_cmd(0);
	tw_wait();
	TWDR = v;
	tw_cmd(0);
	tw_wait();
	tw_stop();
}

/* Polled burst read of n bytes from reg; statuses into codes[]. */
static void mpu_read(uint8_t reg, uint8_t *buf, uint8_t n)
{
	tw_cmd(1 << TWSTA);
	if (tw_wait() != 0x08)
		err |= 4;
	TWDR = MPU << 1;
	tw_cmd(0);
	if (tw_wait() != 0x18)
		err |= 8;
	TWDR = reg;
	tw_cmd(0);
	if (tw_wait() != 0x28)
		err |= 16;
	tw_cmd(1 << TWSTA);
	if (tw_wait() != 0x10)
		err |= 32;
	TWDR = (MPU << 1) | 1;
	tw_cmd(0);
	if (tw_wait() != 0x40)
		err |= 64;
	for (uint8_t i = 0; i < n; i++) {
		tw_cmd(i + 1 < n ? (1 << TWEA) : 0);
		uint8_t s = tw_wait();
		if (s != (i + 1 < n ? 0x50 : 0x58))
			err |= 128;
		buf[i] = TWDR;
	}
	tw_stop();
}

/* Interrupt-driven burst read: the same transfer, one step per TWI ISR. */
static volatile uint8_t isr_step, isr_done, *isr_buf, isr_n, isr_i, isr_reg;

ISR(TWI_vect)
{
	uint8_t s = TWSR & 0xF8;
	if (n_codes < sizeof(codes))
		codes[n_codes++] = s;
	uint8_t ie = (1 << TWIE);
	switch (isr_step++) {
	case 0: TWDR = MPU << 1; TWCR = (1 << TWINT) | (1 << TWEN) | ie; break;
	case 1: TWDR = isr_reg; TWCR = (1 << TWINT) | (1 << TWEN) | ie; break;
	case 2: TWCR = (1 << TWINT) | (1 << TWEN) | (1 << TWSTA) | ie; break;
	case 3: TWDR = (MPU << 1) | 1; TWCR = (1 << TWINT) | (1 << TWEN) | ie; break;
	case 4:
		TWCR = (uint8_t)((1 << TWINT) | (1 << TWEN) | ie | (isr_n > 1 ? (1 << TWEA) : 0));
		break;
	default:
		isr_buf[isr_i++] = TWDR;
		if (isr_i >= isr_n) {
			TWCR = (1 << TWINT) | (1 << TWEN) | (1 << TWSTO);
			isr_done = 1;
		} else {
			TWCR = (uint8_t)((1 << TWINT) | (1 << TWEN) | ie
				| (isr_i + 1 < isr_n ? (1 << TWEA) : 0));
		}
	}
}

static void print_codes(char tag, uint16_t cyc)
{
	printf("%c", tag);
	for (uint8_t i = 0; i < n_codes; i++)
		printf(" %02x", codes[i]);
	printf(" cyc=%u err=%u\n", cyc, err);
}

static uint8_t magnitude(int16_t duty)
{
	return (uint8_t)(duty < 0 ? (duty < -255 ? 255 : -duty) : (duty > 255 ? 255 : duty));
}

/* left IN1 = PD7, IN2 = PB0; right IN3 = PB1, IN4 = PB2 */
static void motors2(int16_t left, int16_t right)
{
	OCR0A = magnitude(left);
	OCR0B = magnitude(right);
	if (left > 0) {
		PORTD |= (1 << PD7);
		PORTB &= (uint8_t)~(1 << PB0);
	} else if (left < 0) {
		PORTD &= (uint8_t)~(1 << PD7);
		PORTB |= (1 << PB0);
	} else {
		PORTD &= (uint8_t)~(1 << PD7);
		PORTB &= (uint8_t)~(1 << PB0);
	}
	if (right > 0)
		PORTB = (uint8_t)((PORTB & ~(1 << PB2)) | (1 << PB1));
	else if (right < 0)
		PORTB = (uint8_t)((PORTB & ~(1 << PB1)) | (1 << PB2));
	else
		PORTB &= (uint8_t)~((1 << PB1) | (1 << PB2));
}

static void motors(int16_t duty)
{
	motors2(duty, duty);
}

static void brake(int16_t duty)
{
	OCR0A = magnitude(duty);
	OCR0B = magnitude(duty);
	PORTD |= (1 << PD7);
	PORTB |= (1 << PB0) | (1 << PB1) | (1 << PB2);
}

/* One conversion of ADC1 against AVcc (REFS0), clk/128. */
static uint16_t adc1(void)
{
	ADMUX = (1 << REFS0) | 1;
	ADCSRA = (1 << ADEN) | (1 << ADSC) | (1 << ADPS2) | (1 << ADPS1) | (1 << ADPS0);
	for (uint16_t n = 0; (ADCSRA & (1 << ADSC)) && n < 60000u; n++)
		;
	uint8_t lo = ADCL;
	return (uint16_t)(((uint16_t)ADCH << 8) | lo);
}

int main(void)
{
	UCSR0A = (1 << U2X0);
	UBRR0 = 1;
	UCSR0B = (1 << TXEN0) | (1 << RXEN0) | (1 << RXCIE0);
	UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
	stdout = &uart_out;

	DDRD |= (1 << PD5) | (1 << PD6) | (1 << PD7);
	DDRB |= (1 << PB0) | (1 << PB1) | (1 << PB2);
	TCCR0A = (1 << COM0A1) | (1 << COM0B1) | (1 << WGM01) | (1 << WGM00);
	TCCR0B = (1 << CS01);
	motors(0);

	TCCR1A = 0;
	TCCR1B = (1 << CS10); /* clk/1: cycles */
	TCCR2A = (1 << WGM21);
	TCCR2B = (1 << CS22) | (1 << CS21); /* clk/256 */
	OCR2A = 124;                        /* 500 Hz */
	TIMSK2 = (1 << OCIE2A);

	TWSR = 0;
	TWBR = PROBE_TWBR;
	sei();

	err = 0;
	n_codes = 0;
	mpu_write(0x6B, 0x01);
	mpu_write(0x19, 0x00);
	mpu_write(0x1A, 0x03);
	mpu_write(0x1B, 0x00);
	mpu_write(0x1C, 0x00);
	uint8_t who = 0;
	mpu_read(0x75, &who, 1);
	printf("W %02x err=%u\n", who, err);

	uint8_t buf[14];
	uint32_t t_ms2 = 0; /* the last tick served */
	uint32_t reported = 0;
again:
	err = 0;
	n_codes = 0;
	uint16_t t0 = TCNT1;
	mpu_read(0x3B, buf, 14);
	uint16_t t1 = TCNT1;
	print_codes('P', (uint16_t)(t1 - t0));

	err = 0;
	n_codes = 0;
	isr_step = 0;
	isr_done = 0;
	isr_buf = buf;
	isr_n = 14;
	isr_i = 0;
	isr_reg = 0x3B;
	t0 = TCNT1;
	TWCR = (1 << TWINT) | (1 << TWEN) | (1 << TWSTA) | (1 << TWIE);
	for (uint16_t n = 0; !isr_done && n < 60000u; n++)
		;
	t1 = TCNT1;
	if (!isr_done)
		err |= 1;
	print_codes('I', (uint16_t)(t1 - t0));

	for (;;) {
		/* Repeat the W/P/I report every 250 ms for a reader that attached late. */
		if (t_ms2 % 125 == 124 && t_ms2 != reported) {
			reported = t_ms2;
			printf("W %02x err=0\n", who);
			goto again;
		}
		uint32_t now;
		do {
			cli();
			now = ticks;
			sei();
		} while (now == t_ms2);
		t_ms2 = now;
		err = 0;
		n_codes = 0;
		mpu_read(0x3B, buf, 14);
		int16_t v[7];
		for (uint8_t i = 0; i < 7; i++)
			v[i] = (int16_t)(((uint16_t)buf[2 * i] << 8) | buf[2 * i + 1]);
		printf("D %lu %d %d %d %d %d %d %d%s\n", (unsigned long)(t_ms2 * 2), v[0], v[1], v[2],
			v[3], v[4], v[5], v[6], err ? " E" : "");
		if (rx_ready) {
			const char *arg = (const char *)rx_line + 1;
			if (rx_line[0] == 'M') {
				motors((int16_t)atoi(arg));
			} else if (rx_line[0] == 'N') {
				char *end;
				int16_t left = (int16_t)strtol(arg, &end, 10);
				motors2(left, (int16_t)strtol(end, NULL, 10));
			} else if (rx_line[0] == 'B') {
				brake((int16_t)atoi(arg));
			} else if (rx_line[0] == 'A') {
				printf("A %u\n", adc1());
			}
			rx_ready = 0;
		}
	}
}
