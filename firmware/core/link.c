/*
 * link.c - see link.h.
 */
#include "link.h"

#include <string.h>

/* The largest message the robot sends is PARAM_ACK. */
#define LINK_TX_MAX PROTO_WIRE_MAX(PROTO_PARAM_ACK_LEN)

void link_init(link_t *l, link_write_fn write, void *ctx)
{
    proto_decoder_init(&l->dec);
    l->tx_seq = 0;
    l->tx_dropped = 0;
    l->write = write;
    l->ctx = ctx;
}

uint8_t link_send(link_t *l, uint8_t msg_id, const uint8_t *payload, uint8_t len)
{
    uint8_t wire[LINK_TX_MAX];
    const size_t n = proto_frame_encode(msg_id, l->tx_seq, payload, len, wire, sizeof wire);
    l->tx_seq++;
    if (n != 0u && l->write(l->ctx, wire, (uint8_t)n)) {
        return 1;
    }
    l->tx_dropped++;
    return 0;
}

uint8_t link_feed(link_t *l, uint8_t byte, proto_frame_t *f)
{
    return proto_decoder_feed(&l->dec, byte, f) == PROTO_FEED_FRAME;
}

uint8_t link_send_telemetry(link_t *l, const proto_telemetry_t *m)
{
    uint8_t p[PROTO_TELEMETRY_LEN];
    return link_send(l, PROTO_MSG_TELEMETRY, p, (uint8_t)proto_pack_telemetry(m, p));
}

uint8_t link_send_hello(link_t *l, const proto_hello_t *m)
{
    uint8_t p[PROTO_HELLO_LEN];
    return link_send(l, PROTO_MSG_HELLO, p, (uint8_t)proto_pack_hello(m, p));
}

uint8_t link_send_param_ack(link_t *l, const proto_param_ack_t *m)
{
    uint8_t p[PROTO_PARAM_ACK_LEN];
    return link_send(l, PROTO_MSG_PARAM_ACK, p, (uint8_t)proto_pack_param_ack(m, p));
}

uint8_t link_send_command_ack(link_t *l, const proto_command_ack_t *m)
{
    uint8_t p[PROTO_COMMAND_ACK_LEN];
    return link_send(l, PROTO_MSG_COMMAND_ACK, p, (uint8_t)proto_pack_command_ack(m, p));
}

uint8_t link_send_event(link_t *l, uint8_t code, uint8_t level, int32_t arg, float value,
                        const char *text)
{
    proto_event_t e;
    uint8_t p[PROTO_EVENT_LEN];
    e.code = code;
    e.level = level;
    e.arg = arg;
    e.value = value;
    memset(e.text, 0, sizeof e.text);
    if (text != NULL) {
        for (uint8_t i = 0; i < PROTO_TEXT_SIZE && text[i] != '\0'; i++) {
            e.text[i] = text[i];
        }
    }
    return link_send(l, PROTO_MSG_EVENT, p, (uint8_t)proto_pack_event(&e, p));
}
