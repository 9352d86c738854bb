/*
 * uart.h - internal to hal/avr: the tick wait sends queued bytes while it idles.
 */
#ifndef UART_H
#define UART_H

void uart_idle_begin(void); /* UDRE interrupt off: the wait loop sends */
void uart_idle_send(void);  /* one byte when the data register is free */
void uart_idle_end(void);   /* interrupt back on if bytes are left */

#endif
