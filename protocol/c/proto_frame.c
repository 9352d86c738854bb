/* Framing of the wire protocol; see proto_frame.h. */
#include "proto_frame.h"

#include <string.h>

/* Decoder flag bits. */
#define PROTO_DEC_IN_FRAME 0x01u     /* at least one byte of the current frame seen */
#define PROTO_DEC_PENDING_ZERO 0x02u /* the last block ended in an implicit 0x00 (unless last) */
#define PROTO_DEC_DISCARD 0x04u      /* error reported: skip to the next 0x00 */

uint16_t proto_crc16_update(uint16_t crc, uint8_t byte) {
    /* The bit loop `crc ^= byte << 8; 8 x (crc = crc & 0x8000 ? crc << 1 ^ 0x1021 : crc << 1)`
     * unrolled algebraically: 0x1021 = x^12 + x^5 + 1, so the feedback of the top byte t
     * is t ^ t>>4 (the x^12 term folding back into the same byte) spread by << 12, << 5
     * and << 0. Same result, no loop, no table. */
    uint16_t x = (uint16_t)((crc >> 8) ^ byte);
    x = (uint16_t)(x ^ (x >> 4));
    return (uint16_t)((crc << 8) ^ (x << 12) ^ (x << 5) ^ x);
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
    uint16_t crc = PROTO_CRC_INIT;
    cobs_writer_t w;
    size_t i;
    size_t n;
    if (len > (size_t)PROTO_FRAME_MAX - PROTO_HEADER_SIZE - PROTO_CRC_SIZE || out_cap < 2u ||
        (payload == NULL && len > 0u)) {
        return 0;
    }
    header[0] = (uint8_t)PROTO_VERSION;
    header[1] = msg_id;
    header[2] = (uint8_t)(seq & 0xFFu);
    header[3] = (uint8_t)(seq >> 8);
    for (i = 0; i < PROTO_HEADER_SIZE; ++i) {
        crc = proto_crc16_update(crc, header[i]);
    }
    for (i = 0; i < len; ++i) {
        crc = proto_crc16_update(crc, payload[i]);
    }
    /* Leave one byte for the delimiter. */
    cobs_begin(&w, out, out_cap - 1u);
    for (i = 0; i < PROTO_HEADER_SIZE; ++i) {
        cobs_put(&w, header[i]);
    }
    for (i = 0; i < len; ++i) {
        cobs_put(&w, payload[i]);
    }
    cobs_put(&w, (uint8_t)(crc >> 8)); /* big-endian, so the CRC over body+crc is 0 */
    cobs_put(&w, (uint8_t)(crc & 0xFFu));
    n = cobs_end(&w);
    if (n == 0u) {
        return 0;
    }
    out[n] = 0u;
    return n + 1u;
}

void proto_decoder_init(proto_decoder_t *dec) { memset(dec, 0, sizeof *dec); }

static void decoder_restart(proto_decoder_t *dec) {
    dec->len = 0;
    dec->block_left = 0;
    dec->flags = 0;
}

static proto_feed_status_t decoder_fail(proto_decoder_t *dec, proto_feed_status_t status,
                                        uint16_t *counter) {
    (*counter)++;
    decoder_restart(dec);
    return status;
}

/* A 0x00 ended the frame in dec->buf[0..len): validate it. */
static proto_feed_status_t decoder_finish(proto_decoder_t *dec, proto_frame_t *out_frame) {
    int plen;
    uint8_t n = dec->len;
    if (dec->block_left != 0u) {
        return decoder_fail(dec, PROTO_FEED_ERR_COBS, &dec->framing_errors);
    }
    if (n < PROTO_HEADER_SIZE + PROTO_CRC_SIZE) {
        return decoder_fail(dec, PROTO_FEED_ERR_LENGTH, &dec->framing_errors);
    }
    if (proto_crc16(dec->buf, n) != 0u) {
        return decoder_fail(dec, PROTO_FEED_ERR_CRC, &dec->crc_errors);
    }
    if (dec->buf[0] != PROTO_VERSION) {
        return decoder_fail(dec, PROTO_FEED_ERR_VERSION, &dec->version_errors);
    }
    plen = proto_payload_len(dec->buf[1]);
    if (plen < 0) {
        return decoder_fail(dec, PROTO_FEED_ERR_UNKNOWN_ID, &dec->unknown_ids);
    }
    if ((size_t)n != (size_t)plen + PROTO_HEADER_SIZE + PROTO_CRC_SIZE) {
        return decoder_fail(dec, PROTO_FEED_ERR_LENGTH, &dec->framing_errors);
    }
    out_frame->msg_id = dec->buf[1];
    out_frame->seq = (uint16_t)(dec->buf[2] | ((uint16_t)dec->buf[3] << 8));
    out_frame->len = (uint8_t)plen;
    out_frame->payload = dec->buf + PROTO_HEADER_SIZE;
    dec->frames++;
    decoder_restart(dec);
    return PROTO_FEED_FRAME;
}

static int decoder_append(proto_decoder_t *dec, uint8_t byte) {
    if (dec->len >= PROTO_FRAME_MAX) {
        return -1;
    }
    dec->buf[dec->len++] = byte;
    return 0;
}

proto_feed_status_t proto_decoder_feed(proto_decoder_t *dec, uint8_t byte,
                                       proto_frame_t *out_frame) {
    if (byte == 0u) {
        if (dec->flags & PROTO_DEC_DISCARD) {
            decoder_restart(dec); /* resynchronised; the error was reported already */
            return PROTO_FEED_NEED_MORE;
        }
        if (!(dec->flags & PROTO_DEC_IN_FRAME)) {
            return PROTO_FEED_NEED_MORE; /* empty frame: back-to-back delimiters */
        }
        return decoder_finish(dec, out_frame);
    }
    if (dec->flags & PROTO_DEC_DISCARD) {
        return PROTO_FEED_NEED_MORE;
    }
    dec->flags |= PROTO_DEC_IN_FRAME;
    if (dec->block_left == 0u) {
        /* A code byte: the previous block's implicit zero is real now that data follows. */
        if ((dec->flags & PROTO_DEC_PENDING_ZERO) && decoder_append(dec, 0u) != 0) {
            dec->framing_errors++;
            dec->flags = PROTO_DEC_DISCARD;
            return PROTO_FEED_ERR_OVERFLOW;
        }
        dec->block_left = (uint8_t)(byte - 1u);
        if (byte == 0xFFu) {
            dec->flags &= (uint8_t)~PROTO_DEC_PENDING_ZERO;
        } else {
            dec->flags |= PROTO_DEC_PENDING_ZERO;
        }
        return PROTO_FEED_NEED_MORE;
    }
    if (decoder_append(dec, byte) != 0) {
        dec->framing_errors++;
        dec->flags = PROTO_DEC_DISCARD;
        return PROTO_FEED_ERR_OVERFLOW;
    }
    dec->block_left--;
    return PROTO_FEED_NEED_MORE;
}
