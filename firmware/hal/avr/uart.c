/*
 * uart.c - USART0 at 1,000,000 baud with interrupt-driven ring buffers.
 *
 * 16 MHz / (8 * (UBRR0 + 1)) with U2X and UBRR0 = 1 is exactly 1 Mbaud.
 * TX: the main loop queues whole frames or nothing; the UDRE interrupt sends.
 * RX: the RX interrupt stores bytes; a full ring drops (and counts) them,
 * the frame decoder then sees a CRC or COBS error and resynchronises.
 * Indices are uint8_t: one writer each side, so no locking is needed.
 *
 * While the main loop waits for its tick it has nothing else to do, so it
 * feeds the transmitter itself (uart_idle_*, with the UDRE interrupt off):
 * the frames of an iteration then leave without ~50 cycles of interrupt
 * entry and exit per byte. Whatever is still queued when the tick comes is
 * sent by the interrupt. So frames queued during an iteration's work leave
 * when the work is done (within ~1 ms) and cost the work nothing.
 */
#include <avr/interrupt.h>
#include <avr/io.h>

#include "hal.h"
#include "uart.h"

#define TX_SIZE 256u /* uint8_t indices wrap by themselves */
/* A whole PARAM_SET frame (133 wire bytes) arrives in 1.3 ms, faster than the loop decodes
 * it (ROBOT_RX_BUDGET bytes an iteration): the ring holds it and a COMMAND beside it. */
#define RX_SIZE 192u

static uint8_t tx_buf[TX_SIZE];
static volatile uint8_t tx_head, tx_tail;
static uint8_t rx_buf[RX_SIZE];
static volatile uint8_t rx_head, rx_tail;
static volatile uint8_t rx_dropped;

ISR(USART_UDRE_vect)
{
    const uint8_t t = tx_tail;
    if (t == tx_head) {
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
        return;
    }
    UDR0 = tx_buf[t];
    tx_tail = (uint8_t)(t + 1u);
}

ISR(USART_RX_vect)
{
    const uint8_t b = UDR0;
    const uint8_t h = rx_head;
    const uint8_t next = h == RX_SIZE - 1u ? 0u : (uint8_t)(h + 1u);
    if (next == rx_tail) {
        rx_dropped++;
        return;
    }
    rx_buf[h] = b;
    rx_head = next;
}

void hal_uart_init(void)
{
    UCSR0A = _BV(U2X0);
    UBRR0 = 1;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

uint8_t hal_uart_rx(uint8_t *b)
{
    const uint8_t t = rx_tail;
    if (t == rx_head) {
        return 0;
    }
    *b = rx_buf[t];
    rx_tail = t == RX_SIZE - 1u ? 0u : (uint8_t)(t + 1u);
    return 1;
}

uint8_t hal_uart_tx(const uint8_t *buf, uint8_t len)
{
    uint8_t h = tx_head;
    const uint8_t free_bytes = (uint8_t)(tx_tail - h - 1u);
    if (len > free_bytes) {
        return 0;
    }
    for (uint8_t i = 0; i < len; i++) {
        tx_buf[h++] = buf[i];
    }
    tx_head = h; /* publish only whole frames */
    /* No interrupt yet: the tick wait sends it (uart_idle_*), or the interrupt after it. */
    return 1;
}

void uart_idle_begin(void)
{
    UCSR0B &= (uint8_t)~_BV(UDRIE0);
}

void uart_idle_send(void)
{
    const uint8_t t = tx_tail;
    if (t != tx_head && (UCSR0A & _BV(UDRE0))) {
        UDR0 = tx_buf[t];
        tx_tail = (uint8_t)(t + 1u);
    }
}

void uart_idle_end(void)
{
    if (tx_tail != tx_head) {
        UCSR0B |= _BV(UDRIE0);
    }
}

uint8_t hal_uart_tx_empty(void)
{
    return tx_head == tx_tail && (UCSR0A & _BV(UDRE0));
}
