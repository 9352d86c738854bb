/*
 * test_link.c - the link's fast framing against the protocol library, and
 * its frames through the protocol decoder.
 */
#include <string.h>

#include "check.h"
#include "link.h"
#include "proto_frame.h"
#include "vectors_gen.h" /* protocol/c/tests: the golden frames, generated from spec.py */

static uint8_t out[256];
static uint8_t out_len;
static int room = 1;

static uint8_t capture(void *ctx, const uint8_t *buf, uint8_t len)
{
    (void)ctx;
    if (!room) {
        return 0;
    }
    memcpy(out, buf, len);
    out_len = len;
    return 1;
}

static void test_crc_step_equals_library_everywhere(void)
{
    long bad = 0;
    for (uint32_t crc = 0; crc <= 0xFFFFu; crc++) {
        for (uint32_t b = 0; b <= 0xFFu; b++) {
            bad += link_crc16_update((uint16_t)crc, (uint8_t)b) !=
                   proto_crc16_update((uint16_t)crc, (uint8_t)b);
            bad += link_crc16_table((uint16_t)crc, (uint8_t)b) !=
                   proto_crc16_update((uint16_t)crc, (uint8_t)b);
        }
    }
    CHECK_EQ_INT(bad, 0);
    /* The CRC-16/CCITT-FALSE check value. */
    uint16_t c = PROTO_CRC_INIT;
    for (const char *p = "123456789"; *p; p++) {
        c = link_crc16_update(c, (uint8_t)*p);
    }
    CHECK_EQ_INT(c, 0x29B1);
}

static void test_frames_equal_proto_frame_encode(void)
{
    link_t l;
    link_init(&l, capture, NULL);
    uint32_t x = 88172645u;
    const uint8_t ids[] = {PROTO_MSG_HELLO, PROTO_MSG_TELEMETRY, PROTO_MSG_PARAM_ACK,
                           PROTO_MSG_COMMAND_ACK, PROTO_MSG_EVENT};
    for (int n = 0; n < 20000; n++) {
        const uint8_t id = ids[n % 5];
        const uint8_t len = (uint8_t)proto_payload_len(id);
        uint8_t payload[PROTO_FRAME_MAX];
        for (uint8_t i = 0; i < len; i++) {
            x ^= x << 13;
            x ^= x >> 17;
            x ^= x << 5;
            /* Plenty of zeros: they are what COBS is about. */
            payload[i] = (x & 3u) == 0u ? 0u : (uint8_t)(x >> 8);
        }
        l.tx_seq = (uint16_t)(x >> 3);
        const uint16_t seq = l.tx_seq;
        CHECK_EQ_INT(link_send(&l, id, payload, len), 1);
        uint8_t ref[PROTO_WIRE_MAX(PROTO_FRAME_MAX)];
        const size_t ref_len = proto_frame_encode(id, seq, payload, len, ref, sizeof ref);
        CHECK_EQ_INT(out_len, ref_len);
        CHECK(memcmp(out, ref, ref_len) == 0);
        /* And the decoder takes it back. */
        proto_decoder_t d;
        proto_decoder_init(&d);
        proto_frame_t f;
        proto_feed_status_t st = PROTO_FEED_NEED_MORE;
        for (uint8_t i = 0; i < out_len; i++) {
            st = proto_decoder_feed(&d, out[i], &f);
        }
        CHECK_EQ_INT(st, PROTO_FEED_FRAME);
        CHECK_EQ_INT(f.msg_id, id);
        CHECK_EQ_INT(f.seq, seq);
        CHECK(f.len == len && memcmp(f.payload, payload, len) == 0);
        if (memcmp(out, ref, ref_len) != 0) {
            break;
        }
    }
}

static void test_full_buffer_drops_and_counts(void)
{
    link_t l;
    link_init(&l, capture, NULL);
    uint8_t p[PROTO_COMMAND_ACK_LEN] = {0};
    room = 0;
    CHECK_EQ_INT(link_send(&l, PROTO_MSG_COMMAND_ACK, p, sizeof p), 0);
    CHECK_EQ_INT(link_send(&l, PROTO_MSG_COMMAND_ACK, p, sizeof p), 0);
    room = 1;
    CHECK_EQ_INT(l.tx_dropped, 2);
    CHECK_EQ_INT(l.tx_seq, 2); /* dropped frames used their numbers: the station sees a gap */
    /* An oversize payload is refused (and counted), never written past the buffer. */
    uint8_t big[PROTO_FRAME_MAX] = {0};
    CHECK_EQ_INT(link_send(&l, PROTO_MSG_EVENT, big, sizeof big), 0);
    CHECK_EQ_INT(l.tx_dropped, 3);
}

/* Every golden frame: the robot-side encoder reproduces it, the link decodes it. */
static void test_golden_vectors(void)
{
    link_t l;
    link_init(&l, capture, NULL);
    int encoded = 0;
    for (unsigned i = 0; i < PROTO_VECTOR_COUNT; i++) {
        const proto_vector_t *v = &proto_vectors[i];
        /* The generated fields <-> payload check, with the firmware's build flags. */
        CHECK_EQ_INT(proto_vector_check(i), 0);
        if (v->msg_id < PROTO_MSG_PARAM_SET) { /* robot -> station: what link_send must emit */
            l.tx_seq = v->seq;
            CHECK_EQ_INT(link_send(&l, v->msg_id, (const uint8_t *)v->payload,
                                   (uint8_t)v->payload_len),
                         1);
            CHECK_EQ_INT(out_len, v->frame_len);
            if (memcmp(out, v->frame, v->frame_len) != 0) {
                fprintf(stderr, "golden vector %s: link_send differs\n", v->name);
                CHECK(0);
            }
            encoded++;
        }
        proto_frame_t f;
        int frames = 0;
        for (size_t k = 0; k < v->frame_len; k++) {
            if (link_feed(&l, (uint8_t)v->frame[k], &f)) {
                frames++;
                CHECK_EQ_INT(k, v->frame_len - 1u);
                CHECK_EQ_INT(f.msg_id, v->msg_id);
                CHECK_EQ_INT(f.seq, v->seq);
                CHECK(f.len == v->payload_len && memcmp(f.payload, v->payload, f.len) == 0);
            }
        }
        CHECK_EQ_INT(frames, 1);
    }
    CHECK(encoded >= 10);
    /* The invalid ones never come out as frames, and the link resynchronises after each. */
    for (unsigned i = 0; i < sizeof proto_invalid_vectors / sizeof proto_invalid_vectors[0]; i++) {
        const proto_invalid_vector_t *v = &proto_invalid_vectors[i];
        proto_frame_t f;
        for (size_t k = 0; k < v->frame_len; k++) {
            CHECK_EQ_INT(link_feed(&l, (uint8_t)v->frame[k], &f), 0);
        }
        const proto_vector_t *good = &proto_vectors[0];
        int frames = 0;
        for (size_t k = 0; k < good->frame_len; k++) {
            frames += link_feed(&l, (uint8_t)good->frame[k], &f);
        }
        CHECK_EQ_INT(frames, 1);
    }
}

int main(void)
{
    test_golden_vectors();
    test_crc_step_equals_library_everywhere();
    test_frames_equal_proto_frame_encode();
    test_full_buffer_drops_and_counts();
    return check_exit("test_link");
}
