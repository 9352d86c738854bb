/*
 * link.h - frames in and out over a byte stream (the UART on the robot).
 *
 * Out: each message is packed (proto_gen), framed (COBS + CRC, proto_frame)
 * and handed to a write hook that queues the whole frame or nothing; a frame
 * that does not fit is dropped and counted, never waited for. Every frame
 * takes the next sequence number, dropped or not, so the station sees a gap
 * for each drop.
 * In: bytes go through the incremental decoder; complete frames come back.
 */
#ifndef LINK_H
#define LINK_H

#include <stdint.h>

#include "proto_frame.h"
#include "proto_gen.h"

/* Queue buf[0..len) as a whole; return 1 when queued, 0 when there is no room. */
typedef uint8_t (*link_write_fn)(void *ctx, const uint8_t *buf, uint8_t len);

typedef struct {
    proto_decoder_t dec;
    uint16_t tx_seq;
    uint16_t tx_dropped; /* frames dropped on a full TX buffer (wraps) */
    link_write_fn write;
    void *ctx;
} link_t;

void link_init(link_t *l, link_write_fn write, void *ctx);

/* One CRC-16/CCITT-FALSE step, equal to proto_crc16_update (fast shift/xor form). */
uint16_t link_crc16_update(uint16_t crc, uint8_t byte);

/* The same step by table (what link_send runs; the table is in flash on the AVR). */
uint16_t link_crc16_table(uint16_t crc, uint8_t byte);

/*
 * Frame and queue one payload; returns 1 when queued, 0 when dropped. The
 * bytes are exactly proto_frame_encode's (one pass of COBS, then the CRC over the
 * encoded bytes; crc3 and 0x00 appended).
 */
uint8_t link_send(link_t *l, uint8_t msg_id, const uint8_t *payload, uint8_t len);

/* Feed one received byte; returns 1 and fills *f when it completed a good frame. */
uint8_t link_feed(link_t *l, uint8_t byte, proto_frame_t *f);

uint8_t link_send_telemetry(link_t *l, const proto_telemetry_t *m);
uint8_t link_send_hello(link_t *l, const proto_hello_t *m);
uint8_t link_send_param_ack(link_t *l, const proto_param_ack_t *m);
uint8_t link_send_command_ack(link_t *l, const proto_command_ack_t *m);
/* EVENT with a short ASCII text (truncated to PROTO_TEXT_SIZE, NUL-padded). */
uint8_t link_send_event(link_t *l, uint8_t code, uint8_t level, int32_t arg, float value,
                        const char *text);

#endif
