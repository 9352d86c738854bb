/*
 * link.c - see link.h.
 */
#include "link.h"

#include <stdint.h>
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

/*
 * The same CRC by table, for the frames: crc = (crc << 8) ^ T[(crc >> 8) ^ byte], the
 * 256-entry table split into its high and low bytes. On the AVR the tables live in flash
 * (progmem: two LPM loads a byte, ~12 cycles instead of ~27; 512 B of flash, no RAM).
 * The entries are computed by the preprocessor from the polynomial (T[x] = eight
 * shift/xor steps of x << 8), so there is no hand-typed table to get wrong; test_link
 * checks the table against link_crc16_update for every byte and register value.
 */
#if defined(__AVR__)
#define LINK_FLASH __attribute__((__progmem__))
/* One byte from flash (LPM through Z): what avr-libc's pgm_read_byte does, without its
 * header in the portable core. */
static inline uint8_t link_rom(const uint8_t *a)
{
    uint8_t v;
    __asm__("lpm %0, Z" : "=r"(v) : "z"(a));
    return v;
}
#else
#define LINK_FLASH
#define link_rom(a) (*(a))
#endif
#define LINK_S(c) ((((c) << 1) ^ ((((c) >> 15) & 1UL) * 0x1021UL)) & 0xFFFFUL)
#define LINK_T(x) LINK_S(LINK_S(LINK_S(LINK_S(LINK_S(LINK_S(LINK_S(LINK_S((0UL + (x)) << 8))))))))
#define LINK_TH(x) (uint8_t)(LINK_T(x) >> 8)
#define LINK_TL(x) (uint8_t)(LINK_T(x) & 0xFFu)
#define LINK_R4(M, x) M(x), M((x) + 1), M((x) + 2), M((x) + 3)
#define LINK_R16(M, x) LINK_R4(M, x), LINK_R4(M, (x) + 4), LINK_R4(M, (x) + 8), LINK_R4(M, (x) + 12)
#define LINK_R64(M, x) \
    LINK_R16(M, x), LINK_R16(M, (x) + 16), LINK_R16(M, (x) + 32), LINK_R16(M, (x) + 48)
#define LINK_R256(M) LINK_R64(M, 0), LINK_R64(M, 64), LINK_R64(M, 128), LINK_R64(M, 192)
/* [0, 256): the high bytes, [256, 512): the low bytes; page-aligned, so that on the AVR
 * the index is ZL and the two halves are two values of ZH. */
static const LINK_FLASH uint8_t link_crc_tab[512] __attribute__((aligned(256))) = {
    LINK_R256(LINK_TH), LINK_R256(LINK_TL)};

uint16_t link_crc16_update(uint16_t crc, uint8_t byte)
{
    uint8_t hi = (uint8_t)(crc >> 8), lo = (uint8_t)crc;
    LINK_CRC_STEP(hi, lo, byte);
    return (uint16_t)((uint16_t)hi << 8 | lo);
}

uint16_t link_crc16_table(uint16_t crc, uint8_t byte)
{
    const uint8_t x = (uint8_t)((crc >> 8) ^ byte);
    return (uint16_t)((uint16_t)(uint8_t)(crc ^ link_rom(link_crc_tab + x)) << 8 |
                      link_rom(link_crc_tab + 256 + x));
}

/* Where a frame's payload goes in its wire buffer: after the code byte and the header. */
#define LINK_PAYLOAD_AT (1u + PROTO_HEADER_SIZE)

/*
 * The frame in wire[] (its payload already at wire + LINK_PAYLOAD_AT, len bytes) encoded
 * and written. The same bytes as proto_frame_encode (the host tests compare them):
 * COBS(header | payload) crc3 0x00, the CRC over the encoded bytes. COBS in place: the
 * header and payload already sit where their encoding goes (one byte after the code
 * byte), so a non-zero byte stays as it is and only a zero changes, into the next
 * block's code slot, once the current block's code byte (the distance to it) has been
 * patched in: a load and a test per byte, no copy. Then the CRC over the finished
 * encoding in a tight pointer loop by table (link_crc16_table; the code bytes are only
 * known once their block ends, so the CRC cannot run alongside). A full COBS block (254
 * data bytes) cannot occur: bodies are <= PROTO_BODY_MAX bytes.
 */
static uint8_t send_in_place(link_t *l, uint8_t msg_id, uint8_t *wire, uint8_t len)
{
    const uint16_t seq = l->tx_seq++;
    if ((size_t)len + PROTO_HEADER_SIZE > PROTO_FRAME_MAX) {
        l->tx_dropped++;
        return 0;
    }
    wire[1] = PROTO_VERSION;
    wire[2] = msg_id;
    wire[3] = (uint8_t)(seq & 0xFFu);
    wire[4] = (uint8_t)(seq >> 8);
    uint8_t *code_at = wire; /* the current block's code byte */
    uint8_t *w = wire + 1;   /* next byte to look at */
    const uint8_t n_body = (uint8_t)(PROTO_HEADER_SIZE + len); /* >= 4 */
#if defined(__AVR__)
    /*
     * The same loop in AVR assembler: w stays in Z and the code slot in X; a non-zero
     * byte falls through every branch, 7 cycles (the copying loop before took 10). Block
     * lengths fit a byte, so the code byte is ZL - 1 - the slot's low byte (Z has passed
     * the zero by then).
     */
    {
        uint8_t n = n_body, b, d;
        __asm__ volatile("1:  ld   %[b], Z+\n\t"
                         "    tst  %[b]\n\t"
                         "    breq 3f\n\t"
                         "2:  dec  %[n]\n\t"
                         "    brne 1b\n\t"
                         "    rjmp 4f\n\t"
                         "3:  mov  %[d], r30\n\t"
                         "    sub  %[d], %A[c]\n\t"
                         "    dec  %[d]\n\t"
                         "    st   X, %[d]\n\t"
                         "    movw r26, r30\n\t"
                         "    sbiw r26, 1\n\t"
                         "    rjmp 2b\n\t"
                         "4:\n\t"
                         : [b] "=&r"(b), [d] "=&r"(d), [c] "+x"(code_at), [n] "+r"(n), "+z"(w)
                         :
                         : "memory");
    }
#else
    for (uint8_t n = n_body; n != 0u; n--, w++) {
        if (*w == 0u) {
            *code_at = (uint8_t)(w - code_at); /* 1 + the data bytes since it */
            code_at = w;
        }
    }
#endif
    *code_at = (uint8_t)(w - code_at);
    uint8_t hi = (uint8_t)(PROTO_CRC_INIT >> 8), lo = (uint8_t)PROTO_CRC_INIT;
    const uint8_t *p = wire;
#if defined(__AVR__)
    {
        /* The same loop in AVR assembler: the byte is loaded straight into ZL and xored
         * there, the table's page goes into ZH, and the high half's entry is loaded into hi
         * (its old value is spent by then): 15 cycles a byte (avr-gcc's address arithmetic
         * made it ~24). The frame is never empty (version and msg_id at least), so n > 0. */
        uint8_t n = (uint8_t)(w - wire);
        const uint8_t page = (uint8_t)((uint16_t)(uintptr_t)link_crc_tab >> 8);
        __asm__ volatile("1:  ld   r30, X+\n\t"
                         "    eor  r30, %[hi]\n\t"
                         "    mov  r31, %[pg]\n\t"
                         "    lpm  %[hi], Z\n\t"
                         "    eor  %[hi], %[lo]\n\t"
                         "    inc  r31\n\t"
                         "    lpm  %[lo], Z\n\t"
                         "    dec  %[n]\n\t"
                         "    brne 1b\n\t"
                         : [hi] "+r"(hi), [lo] "+r"(lo), [n] "+r"(n), "+x"(p)
                         : [pg] "r"(page)
                         : "r30", "r31", "memory");
    }
#else
    for (uint8_t n = (uint8_t)(w - wire); n != 0u; n--) {
        const uint8_t x = (uint8_t)(hi ^ *p++);
        hi = (uint8_t)(lo ^ link_rom(link_crc_tab + x));
        lo = link_rom(link_crc_tab + 256 + x);
    }
#endif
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

uint8_t link_send(link_t *l, uint8_t msg_id, const uint8_t *payload, uint8_t len)
{
    uint8_t wire[LINK_TX_MAX];
    if ((size_t)len + PROTO_HEADER_SIZE > PROTO_FRAME_MAX) {
        l->tx_seq++;
        l->tx_dropped++;
        return 0;
    }
    memcpy(wire + LINK_PAYLOAD_AT, payload, len);
    return send_in_place(l, msg_id, wire, len);
}

uint8_t link_feed(link_t *l, uint8_t byte, proto_frame_t *f)
{
    return proto_decoder_feed(&l->dec, byte, f) == PROTO_FEED_FRAME;
}

/* The typed senders pack straight into the wire buffer, where the encoding leaves the
 * bytes (send_in_place). */
uint8_t link_send_telemetry(link_t *l, const proto_telemetry_t *m)
{
    uint8_t wire[PROTO_WIRE_MAX(PROTO_TELEMETRY_LEN)];
    const uint8_t n = (uint8_t)proto_pack_telemetry(m, wire + LINK_PAYLOAD_AT);
    return send_in_place(l, PROTO_MSG_TELEMETRY, wire, n);
}

uint8_t link_send_hello(link_t *l, const proto_hello_t *m)
{
    uint8_t wire[PROTO_WIRE_MAX(PROTO_HELLO_LEN)];
    const uint8_t n = (uint8_t)proto_pack_hello(m, wire + LINK_PAYLOAD_AT);
    return send_in_place(l, PROTO_MSG_HELLO, wire, n);
}

uint8_t link_send_param_ack(link_t *l, const proto_param_ack_t *m)
{
    uint8_t wire[PROTO_WIRE_MAX(PROTO_PARAM_ACK_LEN)];
    const uint8_t n = (uint8_t)proto_pack_param_ack(m, wire + LINK_PAYLOAD_AT);
    return send_in_place(l, PROTO_MSG_PARAM_ACK, wire, n);
}

uint8_t link_send_command_ack(link_t *l, const proto_command_ack_t *m)
{
    uint8_t wire[PROTO_WIRE_MAX(PROTO_COMMAND_ACK_LEN)];
    const uint8_t n = (uint8_t)proto_pack_command_ack(m, wire + LINK_PAYLOAD_AT);
    return send_in_place(l, PROTO_MSG_COMMAND_ACK, wire, n);
}

uint8_t link_send_event(link_t *l, uint8_t code, uint8_t level, int32_t arg, float value,
                        const char *text)
{
    proto_event_t e;
    uint8_t wire[PROTO_WIRE_MAX(PROTO_EVENT_LEN)];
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
    const uint8_t n = (uint8_t)proto_pack_event(&e, wire + LINK_PAYLOAD_AT);
    return send_in_place(l, PROTO_MSG_EVENT, wire, n);
}
