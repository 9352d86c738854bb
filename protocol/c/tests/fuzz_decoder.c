/* libFuzzer target for the C protocol code (built by `make -C protocol/c fuzz` with
 * clang -fsanitize=fuzzer,address,undefined). Any input is fed byte by byte to the
 * decoder and to the COBS routines; every invariant below aborts when broken:
 * - the decoder never reads or writes outside its state (ASan), whatever the input;
 * - every reported frame has the payload length of its id, re-encodes to a frame that
 *   decodes to the same header and payload, and unpacks/packs back to the same bytes;
 * - at most one status other than NEED_MORE per delimiter (plus one overflow per run);
 * - COBS: decode(encode(x)) == x, and a successful decode re-encodes to a valid frame. */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "proto_frame.h"
#include "proto_gen.h"

#define REQUIRE(cond)    \
    do {                 \
        if (!(cond)) {   \
            abort();     \
        }                \
    } while (0)

#define ROUNDTRIP(ID, name)                                                    \
    case PROTO_MSG_##ID: {                                                     \
        proto_##name##_t m;                                                    \
        REQUIRE(proto_unpack_##name(p, len, &m) == 0);                         \
        REQUIRE(proto_pack_##name(&m, out) == len && memcmp(out, p, len) == 0); \
        REQUIRE(proto_unpack_##name(p, len + 1u, &m) == -1);                   \
        break;                                                                 \
    }

static void check_payload(uint8_t msg_id, const uint8_t *p, size_t len) {
    uint8_t out[PROTO_BODY_MAX];
    switch (msg_id) {
        ROUNDTRIP(HELLO, hello)
        ROUNDTRIP(TELEMETRY, telemetry)
        ROUNDTRIP(PARAM_ACK, param_ack)
        ROUNDTRIP(COMMAND_ACK, command_ack)
        ROUNDTRIP(EVENT, event)
        ROUNDTRIP(PARAM_SET, param_set)
        ROUNDTRIP(PARAM_GET, param_get)
        ROUNDTRIP(COMMAND, command)
    default:
        abort(); /* a frame with an id the spec does not know was reported as good */
    }
}

static void check_frame(const proto_frame_t *f) {
    uint8_t wire[PROTO_WIRE_MAX(PROTO_BODY_MAX)];
    proto_decoder_t again;
    proto_frame_t g;
    size_t n;
    size_t i;
    int found = 0;
    REQUIRE(proto_payload_len(f->msg_id) == (int)f->len);
    check_payload(f->msg_id, f->payload, f->len);
    n = proto_frame_encode(f->msg_id, f->seq, f->payload, f->len, wire, sizeof wire);
    REQUIRE(n > 0u && wire[n - 1u] == 0u);
    proto_decoder_init(&again);
    for (i = 0; i < n; ++i) {
        proto_feed_status_t st = proto_decoder_feed(&again, wire[i], &g);
        if (st == PROTO_FEED_FRAME) {
            REQUIRE(i == n - 1u && g.msg_id == f->msg_id && g.seq == f->seq && g.len == f->len);
            REQUIRE(memcmp(g.payload, f->payload, f->len) == 0);
            found = 1;
        } else {
            REQUIRE(st == PROTO_FEED_NEED_MORE);
        }
    }
    REQUIRE(found);
}

static void check_cobs(const uint8_t *data, size_t size) {
    static uint8_t enc[PROTO_COBS_ENC_MAX(4096)];
    static uint8_t dec[4096];
    size_t n;
    size_t k;
    if (size > 4096u) {
        return;
    }
    n = proto_cobs_encode(data, size, enc, sizeof enc);
    REQUIRE(n > 0u && n <= PROTO_COBS_ENC_MAX(size) && memchr(enc, 0, n) == NULL);
    k = proto_cobs_decode(enc, n, dec, sizeof dec);
    REQUIRE(k == size && memcmp(dec, data, size) == 0);
    /* Decoding arbitrary bytes: either an error or something that encodes back to the
     * same bytes (up to the encoder's canonical form, which decodes the same). */
    k = proto_cobs_decode(data, size, dec, sizeof dec);
    if (k != (size_t)-1) {
        size_t k2;
        n = proto_cobs_encode(dec, k, enc, sizeof enc);
        REQUIRE(n > 0u);
        k2 = proto_cobs_decode(enc, n, dec + 0, sizeof dec);
        REQUIRE(k2 == k);
    }
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    proto_decoder_t dec;
    proto_frame_t frame;
    size_t i;
    size_t zeros = 0;
    size_t reports = 0;
    size_t overflows = 0;
    uint32_t errors;
    proto_decoder_init(&dec);
    for (i = 0; i < size; ++i) {
        proto_feed_status_t st = proto_decoder_feed(&dec, data[i], &frame);
        REQUIRE(dec.len <= PROTO_ENCODED_MAX);
        if (data[i] == 0u) {
            ++zeros;
        }
        switch (st) {
        case PROTO_FEED_NEED_MORE:
            break;
        case PROTO_FEED_FRAME:
            REQUIRE(data[i] == 0u);
            check_frame(&frame);
            ++reports;
            break;
        case PROTO_FEED_ERR_OVERFLOW:
            REQUIRE(data[i] != 0u);
            ++overflows;
            break;
        case PROTO_FEED_ERR_CRC:
        case PROTO_FEED_ERR_COBS:
        case PROTO_FEED_ERR_LENGTH:
        case PROTO_FEED_ERR_VERSION:
        case PROTO_FEED_ERR_UNKNOWN_ID:
            REQUIRE(data[i] == 0u);
            ++reports;
            break;
        default:
            abort();
        }
    }
    REQUIRE(reports <= zeros);
    REQUIRE(overflows <= zeros + 1u);
    errors = (uint32_t)dec.crc_errors + dec.framing_errors + dec.version_errors + dec.unknown_ids;
    REQUIRE(size > 60000u || (size_t)errors + dec.frames == reports + overflows);
    check_cobs(data, size);
    return 0;
}
