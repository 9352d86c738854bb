/* Framing of the wire protocol: CRC-16/CCITT-FALSE, COBS, frame encoding and an
 * incremental byte-wise decoder. See protocol/SPEC.md for the byte layout.
 *
 * On the wire (protocol version 2): COBS(body) crc3 0x00, body = version:u8 msg_id:u8
 * seq:u16LE payload, crc3 = the CRC-16/CCITT-FALSE of the COBS-encoded bytes as three
 * zero-free bytes 0x80|crc&0x7F, 0x80|(crc>>7)&0x7F, 0x80|crc>>14.
 * Portable C99: only <stdint.h>, <stddef.h>, <string.h>; no AVR headers, no malloc,
 * no tables in RAM (the ATmega328P has 2 KiB in all). Hand-written, not generated. */
#ifndef PROTO_FRAME_H
#define PROTO_FRAME_H

#include <stddef.h>
#include <stdint.h>

#include "proto_gen.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Longest body (header + payload) a decoder accepts. */
#define PROTO_FRAME_MAX PROTO_BODY_MAX
/* Worst-case COBS encoding of n bytes (one code byte per 254 bytes, at least one),
 * without the 0x00 delimiter. */
#define PROTO_COBS_ENC_MAX(n) ((size_t)(n) + ((size_t)(n) / 254u) + 1u)
/* Worst-case wire size of a frame with a payload of n bytes, crc3 and delimiter included. */
#define PROTO_WIRE_MAX(n) (PROTO_COBS_ENC_MAX(PROTO_HEADER_SIZE + (n)) + PROTO_CRC_SIZE + 1u)
/* Initial value of the CRC-16/CCITT-FALSE register. */
#define PROTO_CRC_INIT 0xFFFFu

/* One CRC-16/CCITT-FALSE step (poly 0x1021, no reflection, xorout 0): the same as
 * avr-libc's _crc_xmodem_update. Start from PROTO_CRC_INIT. Shift/xor: no 512-byte table. */
uint16_t proto_crc16_update(uint16_t crc, uint8_t byte);

/* CRC-16/CCITT-FALSE of data[0..len) from PROTO_CRC_INIT. On the wire it covers the
 * COBS-encoded body (the bytes before crc3). */
uint16_t proto_crc16(const uint8_t *data, size_t len);

/* Write crc3, the three zero-free wire bytes of crc, to out[0..3). */
void proto_crc3(uint16_t crc, uint8_t *out);

/* COBS-encode src[0..len) into dst (capacity dst_cap, no delimiter written).
 * Returns the encoded length, or 0 when dst_cap < PROTO_COBS_ENC_MAX(len) would be
 * exceeded. src and dst must not overlap. */
size_t proto_cobs_encode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_cap);

/* COBS-decode src[0..len) (no delimiter) into dst (capacity dst_cap).
 * Returns the decoded length, or (size_t)-1 on a 0x00 in src, a truncated block, or
 * when dst_cap is too small. dst may equal src (decoding never writes ahead of reading). */
size_t proto_cobs_decode(const uint8_t *src, size_t len, uint8_t *dst, size_t dst_cap);

/* Build one wire frame: COBS(version msg_id seq payload) crc3 0x00 into out (capacity
 * out_cap; PROTO_WIRE_MAX(len) always suffices). Returns the bytes written including the
 * delimiter, or 0 when len would make the body exceed PROTO_FRAME_MAX or out_cap is too
 * small. Needs no buffer besides out (COBS on the fly, then the CRC over what it wrote). */
size_t proto_frame_encode(uint8_t msg_id, uint16_t seq, const uint8_t *payload, size_t len,
                          uint8_t *out, size_t out_cap);

/* What proto_decoder_feed reports for one byte. */
typedef enum {
    PROTO_FEED_NEED_MORE = 0,  /* no complete frame yet (also: empty frame, bytes skipped) */
    PROTO_FEED_FRAME,          /* *out_frame holds a good frame */
    PROTO_FEED_ERR_CRC,        /* frame ended, CRC mismatch (or a crc3 top bit clear) */
    PROTO_FEED_ERR_COBS,       /* good CRC, but the frame ended inside a COBS block */
    PROTO_FEED_ERR_LENGTH,     /* shorter than a bare header's frame, or wrong for the msg id */
    PROTO_FEED_ERR_OVERFLOW,   /* over PROTO_ENCODED_MAX wire bytes; skipping to the next 0x00 */
    PROTO_FEED_ERR_VERSION,    /* header version != PROTO_VERSION */
    PROTO_FEED_ERR_UNKNOWN_ID  /* msg id not in the spec */
} proto_feed_status_t;

/* A decoded frame. payload points into the decoder's buffer: valid until the next feed. */
typedef struct {
    uint8_t msg_id;
    uint16_t seq;
    uint8_t len; /* payload length, equals proto_payload_len(msg_id) */
    const uint8_t *payload;
} proto_frame_t;

/* Incremental decoder state: 110 bytes. Counters are u16 and wrap. framing_errors counts
 * COBS, length and overflow errors (as the station's StreamDecoder does). A frame is kept
 * as received (COBS(body) crc3, at most PROTO_ENCODED_MAX bytes); at its 0x00 the CRC runs
 * over the bytes before crc3 and only then is COBS decoded, in place: so both see exactly
 * the bytes before crc3, and a byte costs one store until the delimiter. */
typedef struct {
    uint8_t buf[PROTO_ENCODED_MAX]; /* the frame so far; the decoded body after a FRAME */
    uint8_t len;                    /* bytes in buf */
    uint8_t flags;                  /* PROTO_DEC_* bits (private) */
    uint16_t frames;
    uint16_t crc_errors;
    uint16_t framing_errors;
    uint16_t version_errors;
    uint16_t unknown_ids;
} proto_decoder_t;

/* Reset *dec to the start of a frame with all counters 0. */
void proto_decoder_init(proto_decoder_t *dec);

/* Feed one received byte. Returns PROTO_FEED_FRAME with *out_frame filled when the byte
 * was the 0x00 ending a good frame, an ERR_* status once per bad frame (the decoder then
 * resynchronises at the next 0x00 by itself), or PROTO_FEED_NEED_MORE. Never blocks,
 * never reads beyond its buffer whatever the input. */
proto_feed_status_t proto_decoder_feed(proto_decoder_t *dec, uint8_t byte,
                                       proto_frame_t *out_frame);

#ifdef __cplusplus
}
#endif

#endif /* PROTO_FRAME_H */
