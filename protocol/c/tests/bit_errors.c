/* Exhaustive bit-error test of the framing (run by `make -C protocol/c bit-errors`).
 *
 * Takes the golden TELEMETRY frame "telemetry_typical" (73 bytes with crc3 and its
 * delimiter, so 584 bit positions) and, for k = 1, 2, 3, flips every combination of k bits
 * of it (C(584,3) = 33,025,784 patterns for k = 3). Each corrupted frame is fed to a
 * decoder that has just decoded an intact frame, followed by two intact frames B and C. A
 * pattern passes when no frame comes out of the corrupted region (the error is detected)
 * and C decodes (the decoder recovered; B may be lost when the flipped bits destroyed the
 * delimiter that ends the corrupted frame, merging it with B).
 *
 * Protocol version 2 computes the CRC over the COBS-encoded bytes and sends it as crc3
 * (three 7-bit bytes with the top bit set), so a flipped COBS code byte is an ordinary
 * bit error of the CRC codeword, which CRC-16/CCITT-FALSE (Hamming distance 4 below 32751
 * bits) always detects. (Version 1 had the CRC inside the COBS encoding: a flipped code
 * byte moved zeros and turned a 1-3 bit wire error into a many-bit body error; this test
 * found 24 undetected 3-bit patterns there.) The program reports, per k: all patterns,
 * those without a code-byte or delimiter flip, how many reached the CRC check and failed
 * it, and the undetected ones. Exit status 1 when any pattern goes undetected or the
 * decoder does not recover. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "proto_frame.h"
#include "vectors_gen.h"

typedef struct {
    unsigned long patterns;
    unsigned long data_only;
    unsigned long reached_crc;
    unsigned long reached_crc_code; /* of those, patterns with a code-byte flip */
    unsigned long undetected;
    unsigned long undetected_data_only;
    unsigned long not_recovered;
    unsigned long b_lost;
} result_t;

static int verbose = 0; /* -v: print every undetected corrupted frame */

/* is_code[i]: byte i of the intact frame is a COBS code byte or the delimiter. */
static uint8_t is_code[PROTO_WIRE_MAX(PROTO_BODY_MAX)];

static const proto_vector_t *find(const char *name) {
    size_t i;
    for (i = 0; i < PROTO_VECTOR_COUNT; ++i) {
        if (strcmp(proto_vectors[i].name, name) == 0) {
            return &proto_vectors[i];
        }
    }
    return NULL;
}

static int feed(proto_decoder_t *dec, const uint8_t *data, size_t len, uint16_t *last_seq,
                unsigned long *crc_errors) {
    proto_frame_t f;
    int frames = 0;
    size_t i;
    for (i = 0; i < len; ++i) {
        proto_feed_status_t st = proto_decoder_feed(dec, data[i], &f);
        if (st == PROTO_FEED_FRAME) {
            ++frames;
            *last_seq = f.seq;
        } else if (st == PROTO_FEED_ERR_CRC && crc_errors != NULL) {
            ++*crc_errors;
        }
    }
    return frames;
}

/* snap[q]: the decoder after the intact frame A and the first q bytes of the frame under
 * test. A pattern whose first flip is in byte q starts there: the bytes before are intact. */
static proto_decoder_t snap[PROTO_WIRE_MAX(PROTO_BODY_MAX)];

static void run_pattern(const proto_decoder_t *start, const uint8_t *bad, size_t len,
                        const uint8_t *b, size_t b_len, const uint8_t *c, size_t c_len,
                        uint16_t b_seq, uint16_t c_seq, int data_only, result_t *r) {
    proto_decoder_t dec = *start;
    uint16_t seq = 0;
    int got;
    unsigned long crc_before;
    int frames;
    size_t first = (size_t)(start - snap);
    r->patterns++;
    r->data_only += (unsigned long)data_only;
    crc_before = r->reached_crc;
    frames = feed(&dec, bad + first, len - first, &seq, &r->reached_crc);
    if (!data_only) {
        r->reached_crc_code += r->reached_crc - crc_before;
    }
    if (frames != 0) {
        r->undetected++;
        r->undetected_data_only += (unsigned long)data_only;
        if (verbose) {
            size_t q;
            printf("undetected: ");
            for (q = 0; q < len; ++q) {
                printf("%02x", bad[q]);
            }
            printf("\n");
        }
        return;
    }
    got = feed(&dec, b, b_len, &seq, NULL);
    if (got == 0) {
        r->b_lost++;
    } else if (got != 1 || seq != b_seq) {
        r->undetected++; /* a frame that is not B came out of B's bytes */
        return;
    }
    if (feed(&dec, c, c_len, &seq, NULL) != 1 || seq != c_seq) {
        r->not_recovered++;
    }
}

int main(int argc, char **argv) {
    const proto_vector_t *v = find("telemetry_typical");
    const proto_vector_t *b = find("param_get");
    const proto_vector_t *c = find("command_arm");
    uint8_t frame[PROTO_WIRE_MAX(PROTO_BODY_MAX)];
    proto_decoder_t start;
    size_t n;
    size_t bits;
    size_t i;
    size_t j;
    size_t k;
    int k_bits;
    int failed = 0;
    uint16_t seq = 0;
    verbose = (argc > 1 && strcmp(argv[1], "-v") == 0);
    (void)proto_vector_check; /* the shared vectors header; only its tables are used here */
    if (v == NULL || b == NULL || c == NULL) {
        fprintf(stderr, "golden vectors missing\n");
        return 1;
    }
    n = v->frame_len;
    bits = n * 8u;
    memcpy(frame, v->frame, n);
    proto_decoder_init(&start);
    /* Walk the COBS chain of the intact frame (before crc3) to mark its code bytes. */
    for (i = 0; i < n - 1u - PROTO_CRC_SIZE; i += frame[i]) {
        is_code[i] = 1u;
    }
    is_code[n - 1u] = 1u;
    if (feed(&start, (const uint8_t *)v->frame, n, &seq, NULL) != 1) {
        fprintf(stderr, "the intact frame does not decode\n");
        return 1;
    }
    snap[0] = start;
    for (i = 1; i < n; ++i) {
        snap[i] = snap[i - 1u];
        (void)feed(&snap[i], frame + i - 1u, 1, &seq, NULL);
    }
    for (k_bits = 1; k_bits <= 3; ++k_bits) {
        result_t r = {0, 0, 0, 0, 0, 0, 0, 0};
        for (i = 0; i < bits; ++i) {
            frame[i / 8u] ^= (uint8_t)(1u << (i % 8u));
            if (k_bits == 1) {
                run_pattern(&snap[i / 8u], frame, n, (const uint8_t *)b->frame, b->frame_len,
                            (const uint8_t *)c->frame, c->frame_len, b->seq, c->seq,
                            !is_code[i / 8u], &r);
            }
            for (j = i + 1u; k_bits >= 2 && j < bits; ++j) {
                frame[j / 8u] ^= (uint8_t)(1u << (j % 8u));
                if (k_bits == 2) {
                    run_pattern(&snap[i / 8u], frame, n, (const uint8_t *)b->frame, b->frame_len,
                                (const uint8_t *)c->frame, c->frame_len, b->seq, c->seq,
                                !is_code[i / 8u] && !is_code[j / 8u], &r);
                }
                for (k = j + 1u; k_bits == 3 && k < bits; ++k) {
                    frame[k / 8u] ^= (uint8_t)(1u << (k % 8u));
                    run_pattern(&snap[i / 8u], frame, n, (const uint8_t *)b->frame, b->frame_len,
                                (const uint8_t *)c->frame, c->frame_len, b->seq, c->seq,
                                !is_code[i / 8u] && !is_code[j / 8u] && !is_code[k / 8u], &r);
                    frame[k / 8u] ^= (uint8_t)(1u << (k % 8u));
                }
                frame[j / 8u] ^= (uint8_t)(1u << (j % 8u));
            }
            frame[i / 8u] ^= (uint8_t)(1u << (i % 8u));
        }
        printf("bits=%d patterns=%lu data_only=%lu reached_crc=%lu reached_crc_code=%lu "
               "undetected=%lu undetected_data_only=%lu not_recovered=%lu b_lost=%lu\n",
               k_bits, r.patterns, r.data_only, r.reached_crc, r.reached_crc_code, r.undetected,
               r.undetected_data_only, r.not_recovered, r.b_lost);
        if (r.undetected != 0u || r.not_recovered != 0u) {
            failed = 1;
        }
    }
    return failed;
}
