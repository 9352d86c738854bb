/* Host tests of the C protocol code against the golden vectors (vectors_gen.h, generated
 * from the JSON files in protocol/vectors) and known answers. Built by `make -C protocol/c test`
 * with -fsanitize=address,undefined. `test_proto --write-corpus DIR` writes every golden
 * frame to DIR as seed inputs for the fuzzer. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "proto_frame.h"
#include "proto_gen.h"
#include "vectors_gen.h"

static int failures = 0;
static int checks = 0;

#define CHECK(cond, ...)                                                    \
    do {                                                                    \
        ++checks;                                                           \
        if (!(cond)) {                                                      \
            ++failures;                                                     \
            fprintf(stderr, "FAIL %s:%d: %s: ", __FILE__, __LINE__, #cond); \
            fprintf(stderr, __VA_ARGS__);                                   \
            fputc('\n', stderr);                                            \
        }                                                                   \
    } while (0)

static const uint8_t *u8(const char *s) { return (const uint8_t *)s; }

/* Feed bytes; return the status of the last byte and count FRAME results. */
static proto_feed_status_t feed_all(proto_decoder_t *dec, const uint8_t *data, size_t len,
                                    proto_frame_t *frame, int *frames) {
    proto_feed_status_t st = PROTO_FEED_NEED_MORE;
    size_t i;
    for (i = 0; i < len; ++i) {
        st = proto_decoder_feed(dec, data[i], frame);
        if (st == PROTO_FEED_FRAME && frames != NULL) {
            ++*frames;
        }
    }
    return st;
}

static void test_crc(void) {
    /* The CRC-16/CCITT-FALSE check value (RevEng catalogue): "123456789" -> 0x29B1. */
    CHECK(proto_crc16(u8("123456789"), 9) == 0x29B1u, "got 0x%04x", proto_crc16(u8("123456789"), 9));
    CHECK(proto_crc16(u8(""), 0) == 0xFFFFu, "empty input keeps the init value");
    {
        /* Appended big-endian, the CRC over data+crc is 0: the receiver's check. */
        uint8_t b[11];
        uint16_t c;
        memcpy(b, "123456789", 9);
        c = proto_crc16(b, 9);
        b[9] = (uint8_t)(c >> 8);
        b[10] = (uint8_t)(c & 0xFFu);
        CHECK(proto_crc16(b, 11) == 0u, "residue 0x%04x", proto_crc16(b, 11));
    }
}

static void check_cobs(const char *name, const uint8_t *raw, size_t raw_len, const uint8_t *enc,
                       size_t enc_len) {
    uint8_t out[300];
    uint8_t back[300];
    size_t n = proto_cobs_encode(raw, raw_len, out, sizeof out);
    CHECK(n == enc_len && memcmp(out, enc, enc_len) == 0, "%s: encode (len %zu)", name, n);
    CHECK(n <= PROTO_COBS_ENC_MAX(raw_len), "%s: over PROTO_COBS_ENC_MAX", name);
    n = proto_cobs_decode(enc, enc_len, back, sizeof back);
    CHECK(n == raw_len && memcmp(back, raw, raw_len) == 0, "%s: decode (len %zu)", name, n);
    /* Too small a destination is an error, never an overrun (ASan would see one). */
    if (raw_len > 0u) {
        CHECK(proto_cobs_decode(enc, enc_len, back, raw_len - 1u) == (size_t)-1, "%s: cap", name);
    }
    CHECK(proto_cobs_encode(raw, raw_len, out, enc_len - 1u) == 0u, "%s: encode cap", name);
}

static void test_cobs(void) {
    /* The examples of the COBS paper / Wikipedia. */
    uint8_t big[256];
    uint8_t big_enc[258];
    size_t i;
    check_cobs("00", u8("\x00"), 1, u8("\x01\x01"), 2);
    check_cobs("00 00", u8("\x00\x00"), 2, u8("\x01\x01\x01"), 3);
    check_cobs("00 11 00", u8("\x00\x11\x00"), 3, u8("\x01\x02\x11\x01"), 4);
    check_cobs("11 22 00 33", u8("\x11\x22\x00\x33"), 4, u8("\x03\x11\x22\x02\x33"), 5);
    check_cobs("11 22 33 44", u8("\x11\x22\x33\x44"), 4, u8("\x05\x11\x22\x33\x44"), 5);
    check_cobs("11 00 00 00", u8("\x11\x00\x00\x00"), 4, u8("\x02\x11\x01\x01\x01"), 5);
    check_cobs("empty", u8(""), 0, u8("\x01"), 1);
    /* 01..FE (254 bytes) -> FF 01..FE: a full block at the end gets no extra 01. */
    for (i = 0; i < 254u; ++i) {
        big[i] = (uint8_t)(i + 1u);
        big_enc[i + 1u] = (uint8_t)(i + 1u);
    }
    big_enc[0] = 0xFFu;
    check_cobs("01..FE", big, 254, big_enc, 255);
    /* 01..FF (255 bytes) -> FF 01..FE 02 FF. */
    big[254] = 0xFFu;
    big_enc[255] = 0x02u;
    big_enc[256] = 0xFFu;
    check_cobs("01..FF", big, 255, big_enc, 257);
    /* Invalid encodings. */
    CHECK(proto_cobs_decode(u8("\x05\x11\x22"), 3, big, sizeof big) == (size_t)-1, "truncated");
    CHECK(proto_cobs_decode(u8("\x03\x11\x00"), 3, big, sizeof big) == (size_t)-1, "zero inside");
    CHECK(proto_cobs_decode(u8("\x00"), 1, big, sizeof big) == (size_t)-1, "zero code");
}

static void test_vectors(void) {
    size_t i;
    for (i = 0; i < PROTO_VECTOR_COUNT; ++i) {
        const proto_vector_t *v = &proto_vectors[i];
        uint8_t out[PROTO_WIRE_MAX(PROTO_BODY_MAX)];
        uint8_t body[PROTO_BODY_MAX];
        proto_decoder_t dec;
        proto_frame_t frame;
        size_t n = proto_frame_encode(v->msg_id, v->seq, u8(v->payload), v->payload_len, out,
                                      sizeof out);
        size_t k;
        int rc;
        CHECK(n == v->frame_len && memcmp(out, v->frame, n) == 0, "%s: frame encode", v->name);
        CHECK(n <= PROTO_WIRE_MAX(v->payload_len), "%s: over PROTO_WIRE_MAX", v->name);
        /* The exact-size buffer suffices; one byte less fails cleanly. */
        CHECK(proto_frame_encode(v->msg_id, v->seq, u8(v->payload), v->payload_len, out,
                                 v->frame_len) == v->frame_len, "%s: exact cap", v->name);
        CHECK(proto_frame_encode(v->msg_id, v->seq, u8(v->payload), v->payload_len, out,
                                 v->frame_len - 1u) == 0u, "%s: short cap", v->name);
        CHECK(proto_payload_len(v->msg_id) == (int)v->payload_len, "%s: length", v->name);

        /* COBS(body) crc3 0x00, the CRC over the encoded bytes. */
        k = proto_cobs_decode(u8(v->frame), v->frame_len - 1u - PROTO_CRC_SIZE, body, sizeof body);
        CHECK(k == v->payload_len + PROTO_HEADER_SIZE, "%s: body length", v->name);
        {
            uint8_t crc3[PROTO_CRC_SIZE];
            proto_crc3(proto_crc16(u8(v->frame), v->frame_len - 1u - PROTO_CRC_SIZE), crc3);
            CHECK(memcmp(crc3, u8(v->frame) + v->frame_len - 1u - PROTO_CRC_SIZE,
                         PROTO_CRC_SIZE) == 0, "%s: crc3", v->name);
            CHECK((crc3[0] & crc3[1] & crc3[2] & 0x80u) != 0u && crc3[2] <= 0x83u,
                  "%s: crc3 format", v->name);
        }

        proto_decoder_init(&dec);
        for (k = 0; k + 1u < v->frame_len; ++k) {
            CHECK(proto_decoder_feed(&dec, u8(v->frame)[k], &frame) == PROTO_FEED_NEED_MORE,
                  "%s: byte %zu", v->name, k);
        }
        CHECK(proto_decoder_feed(&dec, 0u, &frame) == PROTO_FEED_FRAME, "%s: decode", v->name);
        CHECK(frame.msg_id == v->msg_id && frame.seq == v->seq && frame.len == v->payload_len &&
                  memcmp(frame.payload, v->payload, v->payload_len) == 0,
              "%s: decoded header/payload", v->name);
        CHECK(dec.frames == 1u, "%s: frames counter", v->name);

        rc = proto_vector_check(i);
        CHECK(rc == 0, "%s: pack/unpack check %d", v->name, rc);
    }
    CHECK(proto_vector_check(PROTO_VECTOR_COUNT) == 6, "out-of-range vector");
}

static void test_invalid(void) {
    size_t i;
    const proto_vector_t *good = &proto_vectors[0];
    for (i = 0; i < PROTO_INVALID_VECTOR_COUNT; ++i) {
        const proto_invalid_vector_t *v = &proto_invalid_vectors[i];
        proto_decoder_t dec;
        proto_frame_t frame;
        size_t k;
        int reported = 0;
        int frames = 0;
        proto_feed_status_t want = v->status;
        proto_decoder_init(&dec);
        for (k = 0; k < v->frame_len; ++k) {
            proto_feed_status_t st = proto_decoder_feed(&dec, u8(v->frame)[k], &frame);
            if (st != PROTO_FEED_NEED_MORE) {
                CHECK(st == want, "%s: status %d, want %d", v->name, (int)st, (int)want);
                ++reported;
            }
        }
        CHECK(reported == 1, "%s: reported %d times", v->name, reported);
        CHECK(dec.frames == 0u, "%s: no frame", v->name);
        /* The next intact frame decodes: the decoder resynchronised. */
        feed_all(&dec, u8(good->frame), good->frame_len, &frame, &frames);
        CHECK(frames == 1 && frame.seq == good->seq, "%s: resync", v->name);
        CHECK(dec.crc_errors + dec.framing_errors + dec.version_errors + dec.unknown_ids == 1u,
              "%s: exactly one error counted", v->name);
        CHECK((want == PROTO_FEED_ERR_CRC) == (dec.crc_errors == 1u), "%s: crc counter", v->name);
        CHECK((want == PROTO_FEED_ERR_VERSION) == (dec.version_errors == 1u), "%s: version", v->name);
        CHECK((want == PROTO_FEED_ERR_UNKNOWN_ID) == (dec.unknown_ids == 1u), "%s: ids", v->name);
    }
}

static void test_stream_with_garbage(void) {
    /* All golden frames, separated by noise; leading garbage and empty frames too. */
    proto_decoder_t dec;
    proto_frame_t frame;
    size_t i;
    int frames = 0;
    static const uint8_t noise[] = {0x13, 0x37, 0x00, 0x00, 0xFF, 0x80, 0x02, 0x00};
    uint8_t longrun[300];
    memset(longrun, 0x42, sizeof longrun);
    proto_decoder_init(&dec);
    feed_all(&dec, longrun, sizeof longrun, &frame, &frames); /* overflow, then skipped */
    for (i = 0; i < PROTO_VECTOR_COUNT; ++i) {
        feed_all(&dec, noise, sizeof noise, &frame, &frames);
        feed_all(&dec, u8(proto_vectors[i].frame), proto_vectors[i].frame_len, &frame, &frames);
        CHECK(frames == (int)i + 1, "frame %zu after garbage", i);
    }
    CHECK(dec.frames == PROTO_VECTOR_COUNT, "frames %u", dec.frames);
    /* Per noise block: "13 37 00" is a 2-byte frame (too short for crc3 and a header),
     * "00" empty, "FF 80 02 00" is too short too. The run of
     * 300 0x42 bytes overflows once, and its tail is skipped up to the first noise 0x00,
     * which swallows that block's first COBS error: 1 + 2 * count - 1. */
    CHECK(dec.framing_errors == 2u * PROTO_VECTOR_COUNT, "framing %u", dec.framing_errors);
    CHECK(dec.crc_errors == 0u, "crc %u", dec.crc_errors);
}

static void test_encode_limits(void) {
    uint8_t payload[PROTO_BODY_MAX];
    uint8_t out[PROTO_WIRE_MAX(PROTO_BODY_MAX)];
    size_t max_payload = PROTO_BODY_MAX - PROTO_HEADER_SIZE;
    proto_decoder_t dec;
    proto_frame_t frame;
    memset(payload, 0, sizeof payload);
    CHECK(proto_frame_encode(PROTO_MSG_TELEMETRY, 0, payload, max_payload + 1u, out, sizeof out) ==
              0u, "payload too long");
    CHECK(proto_frame_encode(PROTO_MSG_TELEMETRY, 0, NULL, 4, out, sizeof out) == 0u, "NULL");
    /* A maximal body is framed fine; the decoder accepts its size (then rejects the id's
     * length), so the limit is exactly PROTO_FRAME_MAX. */
    {
        size_t n = proto_frame_encode(PROTO_MSG_TELEMETRY, 7, payload, max_payload, out, sizeof out);
        proto_decoder_init(&dec);
        CHECK(n > 0u, "max body");
        CHECK(feed_all(&dec, out, n, &frame, NULL) == PROTO_FEED_ERR_LENGTH, "max body length");
    }
}

static void test_params(void) {
    proto_params_t p;
    uint8_t field = 0;
    uint8_t i;
    float lo;
    float hi;
    float zero = 0.0f;
    proto_params_defaults(&p);
    CHECK(proto_params_check(&p, &field) == PROTO_PARAM_STATUS_OK && field == PROTO_FIELD_NONE,
          "defaults valid");
    CHECK(p.k_phi == PROTO_PARAM_K_PHI_DEFAULT && p.loop_hz == 500u, "defaults");
    for (i = 0; i < PROTO_PARAM_COUNT; ++i) {
        CHECK(proto_param_bounds(i, &lo, &hi) == 0 && lo <= hi, "bounds %u", i);
    }
    CHECK(proto_param_bounds(PROTO_PARAM_COUNT, &lo, &hi) == -1, "bounds out of range");
    p.kf_r = 0.0f / zero; /* NaN */
    CHECK(proto_params_check(&p, &field) == PROTO_PARAM_STATUS_NOT_FINITE &&
              field == PROTO_PARAM_KF_R_INDEX, "NaN field %u", field);
    proto_params_defaults(&p);
    p.u_max = 1.0f / zero; /* inf */
    CHECK(proto_params_check(&p, &field) == PROTO_PARAM_STATUS_NOT_FINITE &&
              field == PROTO_PARAM_U_MAX_INDEX, "inf field %u", field);
    proto_params_defaults(&p);
    p.loop_hz = 1001u;
    CHECK(proto_params_check(&p, &field) == PROTO_PARAM_STATUS_OUT_OF_BOUNDS &&
              field == PROTO_PARAM_LOOP_HZ_INDEX, "loop_hz field %u", field);
    proto_params_defaults(&p);
    p.k_phi = PROTO_PARAM_K_PHI_MAX;
    p.r = PROTO_PARAM_R_MIN;
    CHECK(proto_params_check(&p, &field) == PROTO_PARAM_STATUS_OK, "bounds are inclusive");
    p.r = PROTO_PARAM_R_MIN * 0.5f;
    CHECK(proto_params_check(&p, &field) == PROTO_PARAM_STATUS_OUT_OF_BOUNDS &&
              field == PROTO_PARAM_R_INDEX, "r below min");
}

static int write_corpus(const char *dir) {
    size_t i;
    char path[512];
    for (i = 0; i < PROTO_VECTOR_COUNT + PROTO_INVALID_VECTOR_COUNT; ++i) {
        const char *data = i < PROTO_VECTOR_COUNT
                               ? proto_vectors[i].frame
                               : proto_invalid_vectors[i - PROTO_VECTOR_COUNT].frame;
        size_t len = i < PROTO_VECTOR_COUNT ? proto_vectors[i].frame_len
                                            : proto_invalid_vectors[i - PROTO_VECTOR_COUNT].frame_len;
        FILE *f;
        snprintf(path, sizeof path, "%s/seed_%02u", dir, (unsigned)i);
        f = fopen(path, "wb");
        if (f == NULL || fwrite(data, 1, len, f) != len) {
            fprintf(stderr, "cannot write %s\n", path);
            return 1;
        }
        fclose(f);
    }
    return 0;
}

int main(int argc, char **argv) {
    if (argc == 3 && strcmp(argv[1], "--write-corpus") == 0) {
        return write_corpus(argv[2]);
    }
    test_crc();
    test_cobs();
    test_vectors();
    test_invalid();
    test_stream_with_garbage();
    test_encode_limits();
    test_params();
    printf("protocol C tests: %d checks, %d failures (%u vectors, %u invalid)\n", checks, failures,
           (unsigned)PROTO_VECTOR_COUNT, (unsigned)PROTO_INVALID_VECTOR_COUNT);
    return failures == 0 ? EXIT_SUCCESS : EXIT_FAILURE;
}
