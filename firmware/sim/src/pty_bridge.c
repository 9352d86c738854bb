/* pty_bridge.c: UART <-> pty with back-pressure (see pty_bridge.h). */
#define _GNU_SOURCE
#include "pty_bridge.h"

#include <errno.h>
#include <fcntl.h>
#include <poll.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <termios.h>
#include <time.h>
#include <unistd.h>

#include "avr_uart.h"

static uint64_t now_ns(void)
{
	struct timespec ts;
	clock_gettime(CLOCK_MONOTONIC, &ts);
	return (uint64_t)ts.tv_sec * 1000000000ull + (uint64_t)ts.tv_nsec;
}

static void feed_uart(pty_bridge_t *b)
{
	while (b->xon && b->rx_len) {
		uint8_t byte = b->rx[b->rx_head];
		b->rx_head = (b->rx_head + 1) % PTY_RX_BYTES;
		b->rx_len--;
		b->bytes_in++;
		/* may call the XOFF hook, which clears b->xon */
		avr_raise_irq(b->uart_in, byte);
	}
}

static void out_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	pty_bridge_t *b = (pty_bridge_t *)param;
	b->bytes_out++;
	if (b->tx_len == PTY_RING_BYTES) {
		b->overflows++; /* only if servicing stopped: the stall keeps it below */
		return;
	}
	b->tx[(b->tx_head + b->tx_len) % PTY_RING_BYTES] = (uint8_t)value;
	b->tx_len++;
}

static void xon_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	pty_bridge_t *b = (pty_bridge_t *)param;
	b->xon = 1;
	feed_uart(b);
}

static void xoff_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
	(void)irq;
	(void)value;
	((pty_bridge_t *)param)->xon = 0;
}

int pty_bridge_init(struct avr_t *avr, pty_bridge_t *b, char uart)
{
	memset(b, 0, sizeof(*b));
	b->avr = avr;
	b->master = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK);
	if (b->master < 0 || grantpt(b->master) || unlockpt(b->master)
			|| ptsname_r(b->master, b->slave_path, sizeof(b->slave_path)))
		return -1;
	/* Raw on the line discipline (no echo of the robot's bytes back to it,
	 * no CR/LF mangling): the settings live with the master. Opening and
	 * closing the slave once makes the master report POLLHUP while no
	 * reader is attached. */
	int s = open(b->slave_path, O_RDWR | O_NOCTTY);
	if (s < 0)
		return -1;
	struct termios t;
	if (tcgetattr(s, &t) == 0) {
		cfmakeraw(&t);
		tcsetattr(s, TCSANOW, &t);
	}
	close(s);

	/* The UART prints its output as text lines by default, and usleeps
	 * when the firmware reads an empty receiver (POLL_SLEEP): a wall-clock
	 * delay inside simulated time. Both off; pacing is the harness's job. */
	uint32_t flags = 0;
	avr_ioctl(avr, AVR_IOCTL_UART_GET_FLAGS(uart), &flags);
	flags &= ~(uint32_t)(AVR_UART_FLAG_STDIO | AVR_UART_FLAG_POLL_SLEEP);
	avr_ioctl(avr, AVR_IOCTL_UART_SET_FLAGS(uart), &flags);

	b->uart_in = avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_INPUT);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUTPUT),
			out_hook, b);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUT_XON),
			xon_hook, b);
	avr_irq_register_notify(avr_io_getirq(avr, AVR_IOCTL_UART_GETIRQ(uart), UART_IRQ_OUT_XOFF),
			xoff_hook, b);
	return 0;
}

/* Write what the master takes now; returns -1 on hang-up. */
static int drain(pty_bridge_t *b)
{
	while (b->tx_len) {
		size_t chunk = PTY_RING_BYTES - b->tx_head;
		if (chunk > b->tx_len)
			chunk = b->tx_len;
		ssize_t n = write(b->master, b->tx + b->tx_head, chunk);
		if (n < 0) {
			if (errno == EAGAIN || errno == EINTR)
				return 0;
			return -1; /* EIO: no reader */
		}
		b->tx_head = (b->tx_head + (size_t)n) % PTY_RING_BYTES;
		b->tx_len -= (size_t)n;
		b->bytes_written += (uint64_t)n;
	}
	return 0;
}

static void read_input(pty_bridge_t *b)
{
	while (b->rx_len < PTY_RX_BYTES) {
		size_t tail = (b->rx_head + b->rx_len) % PTY_RX_BYTES;
		/* contiguous free space from tail: up to the end or up to head */
		size_t room = PTY_RX_BYTES - b->rx_len;
		if (room > PTY_RX_BYTES - tail)
			room = PTY_RX_BYTES - tail;
		ssize_t n = read(b->master, b->rx + tail, room);
		if (n <= 0)
			return;
		b->rx_len += (size_t)n;
	}
}

static void drop_all(pty_bridge_t *b)
{
	b->bytes_dropped += b->tx_len;
	b->tx_head = b->tx_len = 0;
}

void pty_bridge_service(pty_bridge_t *b, volatile int *stop)
{
	struct pollfd pfd = {.fd = b->master, .events = POLLIN | POLLOUT};
	if (poll(&pfd, 1, 0) < 0)
		return;
	if (pfd.revents & POLLHUP) {
		b->attached = 0;
		drop_all(b);
		return;
	}
	b->attached = 1;
	if (pfd.revents & POLLIN)
		read_input(b);
	feed_uart(b);
	if (drain(b) < 0) {
		drop_all(b);
		return;
	}
	if (b->tx_len <= PTY_STALL_BYTES)
		return;
	/* The reader is slow: hold the simulation until it has taken half. */
	b->stalls++;
	uint64_t t0 = now_ns();
	while (b->tx_len > PTY_STALL_BYTES / 2 && !*stop) {
		pfd.events = POLLOUT;
		if (poll(&pfd, 1, 50) < 0 && errno != EINTR)
			break;
		if (pfd.revents & POLLHUP) {
			b->attached = 0;
			drop_all(b);
			break;
		}
		if (drain(b) < 0) {
			drop_all(b);
			break;
		}
		uint64_t t1 = now_ns(); /* counted as it goes: status asks mid-stall */
		b->stall_ns += t1 - t0;
		t0 = t1;
		if (b->idle)
			b->idle(b->idle_ctx);
	}
	b->stall_ns += now_ns() - t0;
}

void pty_bridge_close(pty_bridge_t *b)
{
	if (b->master >= 0)
		close(b->master);
	b->master = -1;
}
