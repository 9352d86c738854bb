/*
 * uart_flood.c: saturates UART0 at 1 Mbaud, for the pty bridge's tests.
 *
 * Sends 38-byte frames back to back, interrupt-driven from UDRE (as the
 * real firmware's TX does): "F" + 8 hex digits of a frame counter + 28
 * filler bytes + "\n". The first byte received switches to echo mode:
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

static void make_frame(uint32_t n)
{
	static const char hex[] = "0123456789abcdef";
	frame[0] = 'F';
	for (uint8_t i = 0; i < 8; i++)
		frame[1 + i] = (uint8_t)hex[(n >> (28 - 4 * i)) & 15];
	for (uint8_t i = 9; i < 37; i++)
		frame[i] = (uint8_t)('a' + (uint8_t)(n + i) % 26);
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
	make_frame(0);
	UCSR0B = (1 << TXEN0) | (1 << RXEN0) | (1 << RXCIE0) | (1 << UDRIE0);
	sei();
	for (;;)
		;
}
