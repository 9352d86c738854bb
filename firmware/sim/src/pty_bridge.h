/*
 * pty_bridge.h: the AVR's UART0 on a pseudo-terminal, without losing data.
 *
 * Replaces libsimavrparts' uart_pty, which drops on a 512-byte FIFO, hands
 * stale bytes to a late reader and hangs in uart_pty_stop (SIMAVR-NOTES.md,
 * pitfall 2). A 64 KiB ring is filled from the UART output IRQ and written to
 * the pty master (raw, O_NONBLOCK) on every service call (1 ms of simulated
 * time). While a reader is attached and the ring holds more than
 * PTY_STALL_BYTES, the service call blocks until the reader catches up:
 * the simulation stalls instead of losing bytes (back-pressure). While no
 * reader is attached (POLLHUP on the master) the ring is dropped, as an
 * unplugged cable would. The slave is opened and closed once at start-up,
 * because a never-opened slave never reports POLLHUP (pitfall 3). Bytes from
 * the reader go into the UART input as fast as its XON/XOFF IRQs allow.
 * No threads.
 */
#ifndef SIM_PTY_BRIDGE_H
#define SIM_PTY_BRIDGE_H

#include <stddef.h>
#include <stdint.h>

#include "sim_avr.h"

#define PTY_RING_BYTES 65536u
#define PTY_STALL_BYTES 32768u
#define PTY_RX_BYTES 8192u

typedef struct pty_bridge_t {
	struct avr_t *avr;
	avr_irq_t *uart_in;
	int master;
	char slave_path[128];
	uint8_t tx[PTY_RING_BYTES];   /* AVR -> reader */
	size_t tx_head, tx_len;
	uint8_t rx[PTY_RX_BYTES];     /* reader -> AVR */
	size_t rx_head, rx_len;
	int xon;
	int attached;
	uint64_t bytes_out, bytes_written, bytes_dropped, bytes_in, overflows;
	uint64_t stalls, stall_ns;
	void (*idle)(void *ctx);      /* called while stalled (the scenario socket) */
	void *idle_ctx;
} pty_bridge_t;

/* Open the pty and hook UART `uart` ('0'); returns 0 or -1 (errno set). */
int pty_bridge_init(struct avr_t *avr, pty_bridge_t *b, char uart);

/* Move bytes both ways; may block while a slow reader drains the ring.
 * `stop` is polled while blocked (set by a signal handler). */
void pty_bridge_service(pty_bridge_t *b, volatile int *stop);

void pty_bridge_close(pty_bridge_t *b);

#endif
