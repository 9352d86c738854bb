/*
 * uart_flood.c: saturates UART0 at 1 Mbaud, for the pty bridge's tests.
 *
 * Sends 38-byte frames back to back, interrupt-driven from UDRE (as the
 * real firmware's TX does): "F" + 8 hex digits of a frame counter + 28
 * filler bytes ('a' + counter mod 16) + "\n". The first byte received switches to echo mode:
 * from then on every received byte (including that one) is sent back and
 * nothing else.
 */
#include <avr/interrupt.h>
#include <avr/io.h>
#include <stdint.h>

#include "avr_mcu_section.h"
AVR_MCU(F_CPU, "atmega328p");

static uint8_t frame[38];
static volatile uint8_t pos;
static volatile uint32_t seq;
static volatile uint8_t echo;
static volatile uint8_t ring[64];
static volatile uint8_t r_head, r_tail;

/* Next frame: increment the 8 ASCII hex digits in place (no 32-bit shifts:
 * the UDRE ISR must stay short enough to keep the line saturated). */
static void make_frame(uint32_t n)
{
	uint8_t i = 8;
	for (;;) {
		uint8_t c = frame[i];
		if (c == '9') {
			frame[i] = 'a';
			break;
		}
		if (c != 'f') {
			frame[i] = (uint8_t)(c + 1);
			break;
		}
		frame[i] = '0';
		if (--i == 0)
			break;
	}
	uint8_t f = (uint8_t)('a' + (n & 15));
	for (i = 9; i < 37; i++)
		frame[i] = f;
}

static void first_frame(void)
{
	frame[0] = 'F';
	for (uint8_t i = 1; i < 9; i++)
		frame[i] = '0';
	for (uint8_t i = 9; i < 37; i++)
		frame[i] = 'a';
	frame[37] = '\n';
}

ISR(USART_UDRE_vect)
{
	if (echo) {
		if (r_head == r_tail) {
			UCSR0B &= (uint8_t)~(1 << UDRIE0);
			return;
		}
		UDR0 = ring[r_tail];
		r_tail = (uint8_t)((r_tail + 1) & 63);
		return;
	}
	UDR0 = frame[pos++];
	if (pos == sizeof(frame)) {
		pos = 0;
		make_frame(++seq);
	}
}

ISR(USART_RX_vect)
{
	uint8_t c = UDR0;
	if (!echo) {
		echo = 1;
		r_head = r_tail = 0;
	}
	ring[r_head] = c;
	r_head = (uint8_t)((r_head + 1) & 63);
	UCSR0B |= (1 << UDRIE0);
}

int main(void)
{
	UCSR0A = (1 << U2X0);
	UBRR0 = 1;
	UCSR0C = (1 << UCSZ01) | (1 << UCSZ00);
	first_frame();
	UCSR0B = (1 << TXEN0) | (1 << RXEN0) | (1 << RXCIE0) | (1 << UDRIE0);
	sei();
	for (;;)
		;
}
