/* Framing of the wire protocol; see proto_frame.h. */
#include "proto_frame.h"

#include <string.h>

/* Decoder flag bits. */
#define PROTO_DEC_DISCARD 0x04u /* error reported: skip to the next 0x00 */

uint16_t proto_crc16_update(uint16_t crc, uint8_t byte) {
    /* The bit loop `crc ^= byte << 8; 8 x (crc = crc & 0x8000 ? crc << 1 ^ 0x1021 : crc << 1)`
     * unrolled algebraically: 0x1021 = x^12 + x^5 + 1, so the feedback of the top byte t
     * is t ^ t>>4 (the x^12 term folding back into the same byte) spread by << 12, << 5
     * and << 0: crc' = crc << 8 ^ x << 12 ^ x << 5 ^ x. Computed per result byte so an
     * 8-bit CPU never shifts 16 bits (the decoder runs it on every received byte). */
    uint8_t x = (uint8_t)((uint8_t)(crc >> 8) ^ byte);
    uint8_t hi;
    uint8_t lo;
    x = (uint8_t)(x ^ (x >> 4));
    hi = (uint8_t)((uint8_t)crc ^ (uint8_t)(x << 4) ^ (uint8_t)(x >> 3));
    lo = (uint8_t)((uint8_t)(x << 5) ^ x);
    return (uint16_t)((uint16_t)hi << 8 | lo);
}

void proto_crc3(uint16_t crc, uint8_t *out) {
    out[0] = (uint8_t)(0x80u | (crc & 0x7Fu));
    out[1] = (uint8_t)(0x80u | ((crc >> 7) & 0x7Fu));
    out[2] = (uint8_t)(0x80u | (crc >> 14));
}

uint16_t proto_crc16(const uint8_t *data, size_t len) {
    uint16_t crc = PROTO_CRC_INIT;
    size_t i;
    for (i = 0; i < len; ++i) {
        crc = proto_crc16_update(crc, data[i]);
    }
    return crc;
}

/* Streaming COBS encoder over a caller buffer: `code_at` is where the current block's
 * code byte goes, written when the block closes. */
typedef struct {
    uint8_t *dst;
    size_t cap;
    size_t pos;
    size_t code_at;
    uint8_t code;
    int failed;
} cobs_writer_t;

static void cobs_begin(cobs_writer_t *w, uint8_t *dst, size_t cap) {
    w->dst = dst;
    w->cap = cap;
    w->pos = 1; /* room for the first code byte */
    w->code_at = 0;
    w->code = 1;
    w->failed = (cap < 1u);
}

static void cobs_close_block(cobs_writer_t *w) {
    w->dst[w->code_at] = w->code;
    w->code_at = w->pos;
    w->code = 1;
    if (w->pos >= w->cap) {
        w->failed = 1;
    } else {
        w->pos++;
    }
}

static void cobs_put(cobs_writer_t *w, uint8_t byte) {
    if (w->failed) {
        return;
    }
    if (w->code == 0xFFu) {
        /* A full block (254 data bytes) ends without an implicit zero. Closed only when
         * more input follows, so an input ending here gets no extra 0x01 block. */
        cobs_close_block(w);
        if (w->failed) {
            return;
        }
    }
    if (byte == 0u) {
        cobs_close_block(w);
        return;
    }
    if (w->pos >= w->cap) {
        w->failed = 1;
        return;
    }
    w->dst[w->pos++] = byte;
    w->code++;
}

/* Returns the encoded length, or 0 on overflow; writes the last block's code byte. */
static size_t cobs_end(cobs_writer_t *w) {
    if (w->failed) {
        return 0;
    }
    w->dst[w->code_at] = w->code;
    return w->pos;
}

size_t proto_cobs_encode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_cap) {
    cobs_writer_t w;
    size_t i;
    cobs_begin(&w, dst, dst_cap);
    for (i = 0; i < len; ++i) {
        cobs_put(&w, src[i]);
    }
    return cobs_end(&w);
}

size_t proto_cobs_decode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_cap) {
    size_t in = 0;
    size_t out = 0;
    while (in < len) {
        uint8_t code = src[in++];
        uint8_t k;
        if (code == 0u) {
            return (size_t)-1;
        }
        for (k = 1; k < code; ++k) {
            if (in >= len || src[in] == 0u || out >= dst_cap) {
                return (size_t)-1;
            }
            dst[out++] = src[in++];
        }
        if (code != 0xFFu && in < len) {
            if (out >= dst_cap) {
                return (size_t)-1;
            }
            dst[out++] = 0u;
        }
    }
    return out;
}

size_t proto_frame_encode(uint8_t msg_id, uint16_t seq, const uint8_t *payload, size_t len,
                          uint8_t *out, size_t out_cap) {
    uint8_t header[PROTO_HEADER_SIZE];
    cobs_writer_t w;
    size_t i;
    size_t n;
    if (len > (size_t)PROTO_FRAME_MAX - PROTO_HEADER_SIZE || out_cap < PROTO_CRC_SIZE + 2u ||
        (payload == NULL && len > 0u)) {
        return 0;
    }
    header[0] = (uint8_t)PROTO_VERSION;
    header[1] = msg_id;
    header[2] = (uint8_t)(seq & 0xFFu);
    header[3] = (uint8_t)(seq >> 8);
    /* Leave room for crc3 and the delimiter. */
    cobs_begin(&w, out, out_cap - PROTO_CRC_SIZE - 1u);
    for (i = 0; i < PROTO_HEADER_SIZE; ++i) {
        cobs_put(&w, header[i]);
    }
    for (i = 0; i < len; ++i) {
        cobs_put(&w, payload[i]);
    }
    n = cobs_end(&w);
    if (n == 0u) {
        return 0;
    }
    /* The CRC covers the encoded bytes: a flipped code byte is then an ordinary bit error. */
    proto_crc3(proto_crc16(out, n), out + n);
    out[n + PROTO_CRC_SIZE] = 0u;
    return n + PROTO_CRC_SIZE + 1u;
}

void proto_decoder_init(proto_decoder_t *dec) { memset(dec, 0, sizeof *dec); }

static proto_feed_status_t decoder_fail(proto_decoder_t *dec, proto_feed_status_t status,
                                        uint16_t *counter) {
    (*counter)++;
    dec->len = 0;
    dec->flags = 0;
    return status;
}

/* A 0x00 ended the frame held raw in dec->buf[0..len): COBS(body) then crc3. Validate
 * in the order of protocol/SPEC.md: the CRC over the wire bytes before crc3 first, then
 * COBS, decoded in place (the body starts at buf[0]). */
static proto_feed_status_t decoder_finish(proto_decoder_t *dec, proto_frame_t *out_frame) {
    int plen;
    uint8_t n = dec->len;
    uint8_t enc;
    size_t body;
    uint16_t crc;
    if (n < PROTO_HEADER_SIZE + 1u + PROTO_CRC_SIZE) {
        return decoder_fail(dec, PROTO_FEED_ERR_LENGTH, &dec->framing_errors);
    }
    enc = (uint8_t)(n - PROTO_CRC_SIZE);
    crc = proto_crc16(dec->buf, enc);
    if (dec->buf[enc] != (uint8_t)(0x80u | (crc & 0x7Fu)) ||
        dec->buf[enc + 1u] != (uint8_t)(0x80u | ((crc >> 7) & 0x7Fu)) ||
        dec->buf[enc + 2u] != (uint8_t)(0x80u | (crc >> 14))) {
        return decoder_fail(dec, PROTO_FEED_ERR_CRC, &dec->crc_errors);
    }
    body = proto_cobs_decode(dec->buf, enc, dec->buf, enc);
    if (body == (size_t)-1) {
        return decoder_fail(dec, PROTO_FEED_ERR_COBS, &dec->framing_errors);
    }
    if (body < PROTO_HEADER_SIZE) {
        return decoder_fail(dec, PROTO_FEED_ERR_LENGTH, &dec->framing_errors);
    }
    if (dec->buf[0] != PROTO_VERSION) {
        return decoder_fail(dec, PROTO_FEED_ERR_VERSION, &dec->version_errors);
    }
    plen = proto_payload_len(dec->buf[1]);
    if (plen < 0) {
        return decoder_fail(dec, PROTO_FEED_ERR_UNKNOWN_ID, &dec->unknown_ids);
    }
    if (body != (size_t)plen + PROTO_HEADER_SIZE) {
        return decoder_fail(dec, PROTO_FEED_ERR_LENGTH, &dec->framing_errors);
    }
    out_frame->msg_id = dec->buf[1];
    out_frame->seq = (uint16_t)(dec->buf[2] | ((uint16_t)dec->buf[3] << 8));
    out_frame->len = (uint8_t)plen;
    out_frame->payload = dec->buf + PROTO_HEADER_SIZE;
    dec->frames++;
    dec->len = 0;
    dec->flags = 0;
    return PROTO_FEED_FRAME;
}

proto_feed_status_t proto_decoder_feed(proto_decoder_t *dec, uint8_t byte,
                                       proto_frame_t *out_frame) {
    if (byte == 0u) {
        if (dec->flags & PROTO_DEC_DISCARD) {
            dec->flags = 0; /* resynchronised; the error was reported already */
            return PROTO_FEED_NEED_MORE;
        }
        if (dec->len == 0u) {
            return PROTO_FEED_NEED_MORE; /* empty frame: back-to-back delimiters */
        }
        return decoder_finish(dec, out_frame);
    }
    if (dec->flags & PROTO_DEC_DISCARD) {
        return PROTO_FEED_NEED_MORE;
    }
    if (dec->len >= PROTO_ENCODED_MAX) {
        dec->framing_errors++;
        dec->len = 0;
        dec->flags = PROTO_DEC_DISCARD;
        return PROTO_FEED_ERR_OVERFLOW;
    }
    dec->buf[dec->len++] = byte;
    return PROTO_FEED_NEED_MORE;
}
