/*
 * control.h: the scenario side channel, a Unix stream socket.
 *
 * Requests are text lines ("push 1.0\n"); every answer and every stream
 * record is one JSON object per line (see firmware/sim/README.md). Up to
 * CONTROL_MAX_CLIENTS clients; non-blocking; a client that does not read
 * loses stream records (never the simulation's time), and answers once its
 * buffer is full.
 */
#ifndef SIM_CONTROL_H
#define SIM_CONTROL_H

#include <stddef.h>

#define CONTROL_MAX_CLIENTS 4
#define CONTROL_OUT_BYTES 262144
#define CONTROL_LINE_BYTES 256

typedef struct control_client_t {
	int fd;
	char in[CONTROL_LINE_BYTES];
	size_t in_len;
	char out[CONTROL_OUT_BYTES];
	size_t out_len;
	int truth;                 /* wants the truth stream */
	unsigned long dropped;     /* stream records lost */
} control_client_t;

typedef struct control_t {
	int listen_fd;
	char path[108];
	control_client_t c[CONTROL_MAX_CLIENTS];
} control_t;

/* Called for each request line (without newline) of client `id`. */
typedef void (*control_handler_t)(void *ctx, int id, char *line);

/* Listen at path (replacing a stale socket); 0 or -1. */
int control_open(control_t *ctl, const char *path);

/* Accept, read requests (calling handler), flush answers. Never blocks. */
void control_poll(control_t *ctl, control_handler_t handler, void *ctx);

/* Queue a line (a newline is added) for one client. */
void control_send(control_t *ctl, int id, const char *line);

/* Queue a stream record for every client that asked for the truth stream;
 * dropped for a client whose buffer is more than half full. */
void control_stream(control_t *ctl, const char *line);

/* Number of clients wanting the stream. */
int control_streaming(const control_t *ctl);

void control_close(control_t *ctl);

#endif
