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

/*
 * CRC-16/CCITT-FALSE (poly 0x1021, MSB first) one byte at a time without a
 * table, the XMODEM shift/xor form (the algebra of avr-libc's
 * _crc_xmodem_update):
 *   x = (crc >> 8) ^ byte;  x ^= x >> 4;
 *   crc = (crc << 8) ^ (x << 12) ^ (x << 5) ^ x
 * split into the two result bytes so an 8-bit CPU never shifts 16 bits
 * (avr-gcc -Os would loop for those): ~27 AVR cycles instead of ~117.
 */
#define LINK_CRC_STEP(hi, lo, byte)                                                           \
    do {                                                                                      \
        uint8_t x_ = (uint8_t)((hi) ^ (byte));                                                \
        x_ ^= (uint8_t)(x_ >> 4);                                                             \
        const uint8_t x4_ = (uint8_t)(x_ << 4); /* x << 5 is this << 1: one swap, not two */ \
        (hi) = (uint8_t)((lo) ^ x4_ ^ (uint8_t)(x_ >> 3));                                    \
        (lo) = (uint8_t)((uint8_t)(x4_ << 1) ^ x_);                                           \
    } while (0)

uint16_t link_crc16_update(uint16_t crc, uint8_t byte)
{
    uint8_t hi = (uint8_t)(crc >> 8), lo = (uint8_t)crc;
    LINK_CRC_STEP(hi, lo, byte);
    return (uint16_t)((uint16_t)hi << 8 | lo);
}

/* One byte into the single-pass COBS encoder (see link_send). */
#define LINK_COBS_PUT(byte)                                                                   \
    do {                                                                                      \
        const uint8_t b_ = (byte);                                                            \
        if (b_ == 0u) {                                                                       \
            *code_at = code;                                                                  \
            code_at = w++;                                                                    \
            code = 1;                                                                         \
        } else {                                                                              \
            *w++ = b_;                                                                        \
            code++;                                                                           \
        }                                                                                     \
    } while (0)

uint8_t link_send(link_t *l, uint8_t msg_id, const uint8_t *payload, uint8_t len)
{
    /*
     * The same bytes as proto_frame_encode (the host tests compare them):
     * COBS(header | payload) crc3 0x00, the CRC over the encoded bytes. One
     * pass over the input with the state in registers: a single-pass COBS
     * encoder that patches each block's code byte when the block ends, then
     * the CRC over the finished encoding in a tight pointer loop (the code
     * bytes are only known once their block ends, so the CRC cannot run
     * alongside any more). A full COBS block (254 data bytes) cannot occur:
     * bodies are <= 94 bytes.
     */
    uint8_t wire[LINK_TX_MAX];
    const uint16_t seq = l->tx_seq++;
    if ((size_t)len + PROTO_HEADER_SIZE > PROTO_FRAME_MAX) {
        l->tx_dropped++;
        return 0;
    }
    /* version and msg_id are never 0: the first block starts with them. */
    wire[1] = PROTO_VERSION;
    wire[2] = msg_id;
    uint8_t *w = wire + 3;   /* next data byte */
    uint8_t *code_at = wire; /* the current block's code byte */
    uint8_t code = 3;        /* 1 + data bytes in the current block */
    LINK_COBS_PUT((uint8_t)(seq & 0xFFu));
    LINK_COBS_PUT((uint8_t)(seq >> 8));
    for (uint8_t i = 0; i < len; i++) {
        LINK_COBS_PUT(payload[i]);
    }
    *code_at = code;
    uint8_t hi = (uint8_t)(PROTO_CRC_INIT >> 8), lo = (uint8_t)PROTO_CRC_INIT;
    const uint8_t *p = wire;
    for (uint8_t n = (uint8_t)(w - wire); n != 0u; n--) {
        LINK_CRC_STEP(hi, lo, *p++);
    }
    /* crc3: 7 bits per byte, top bit set (never 0x00; a format check). */
    *w++ = (uint8_t)(0x80u | lo);
    *w++ = (uint8_t)(0x80u | (uint8_t)(lo >> 7) | (uint8_t)(hi << 1));
    *w++ = (uint8_t)(0x80u | (hi >> 6));
    *w++ = 0x00u; /* frame delimiter */
    if (l->write(l->ctx, wire, (uint8_t)(w - wire))) {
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
