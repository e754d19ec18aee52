/* Protocol core: CRC check value, frame round trip, corruption and garbage
 * handling of the byte-wise parser, configuration pack/unpack. */
#include <stdio.h>
#include <string.h>

#include "sd_protocol.h"

static int fails, checks;
#define CHECK(c)                                                                                   \
    do {                                                                                           \
        checks++;                                                                                  \
        if (!(c)) {                                                                                \
            fprintf(stderr, "%s:%d: %s\n", __FILE__, __LINE__, #c);                                \
            fails++;                                                                               \
        }                                                                                          \
    } while (0)

static int feed_all(sd_proto_parser *p, const uint8_t *b, size_t n, int *last_type)
{
    size_t i;
    int got = 0;
    for (i = 0; i < n; i++)
        if (sd_proto_feed(p, b[i])) {
            got++;
            *last_type = p->type;
        }
    return got;
}

int main(void)
{
    const uint8_t check[] = "123456789";
    uint8_t pl[SD_PL_EST], frame[SD_PROTO_MAX_FRAME], stream[4 * SD_PROTO_MAX_FRAME];
    uint8_t cbuf[SD_PL_CONFIG];
    sd_proto_parser p;
    sd_proto_config c, d;
    size_t n, i;
    int type = -1;

    /* CRC-16/CCITT-FALSE check value */
    CHECK(sd_proto_crc16(0xFFFF, check, 9) == 0x29B1);

    for (i = 0; i < sizeof(pl); i++)
        pl[i] = (uint8_t)(i * 7 + 1);
    n = sd_proto_encode(frame, SD_PT_EST, 0xBEEF, 0x12345678u, pl, SD_PL_EST);
    CHECK(n == SD_PL_EST + SD_PROTO_OVERHEAD);
    CHECK(frame[0] == 0xA5 && frame[1] == 0x5A && frame[2] == SD_PT_EST && frame[3] == SD_PL_EST);
    CHECK(sd_proto_encode(frame + 200 - 200, 1, 0, 0, pl, SD_PROTO_MAX_PAYLOAD + 1) == 0);
    n = sd_proto_encode(frame, SD_PT_EST, 0xBEEF, 0x12345678u, pl, SD_PL_EST);

    /* clean frame after garbage that contains false syncs */
    sd_proto_parser_init(&p);
    {
        const uint8_t junk[] = {0x00, 0xA5, 0xA5, 0x5A, 0x99, 0xA5, 0x5A, SD_PT_RAW, 3, 0xA5};
        CHECK(feed_all(&p, junk, sizeof(junk), &type) == 0);
    }
    CHECK(feed_all(&p, frame, n, &type) == 1);
    CHECK(type == SD_PT_EST && p.seq == 0xBEEF && p.t_us == 0x12345678u && p.len == SD_PL_EST);
    CHECK(memcmp(p.payload, pl, SD_PL_EST) == 0);

    /* every single-bit error in the body is caught; the next frame still decodes */
    for (i = 2; i < n; i++) {
        int b;
        for (b = 0; b < 8; b++) {
            int got;
            memcpy(stream, frame, n);
            stream[i] ^= (uint8_t)(1u << b);
            memcpy(stream + n, frame, n);
            sd_proto_parser_init(&p);
            got = feed_all(&p, stream, 2 * n, &type);
            CHECK(got == 1);
            CHECK(p.seq == 0xBEEF);
        }
    }
    /* truncated frame: it swallows the start of the next one (no rescan on
     * the board), the frame after that decodes */
    sd_proto_parser_init(&p);
    memcpy(stream, frame, n / 2);
    memcpy(stream + n / 2, frame, n);
    memcpy(stream + n / 2 + n, frame, n);
    CHECK(feed_all(&p, stream, n / 2 + 2 * n, &type) == 1);
    CHECK(p.crc_errors == 1);

    /* configuration round trip, and rejection of bad fields */
    sd_proto_config_defaults(&c);
    c.mode = SD_MODE_EKF_RW;
    c.rate_hz = 100;
    c.mag_ref[0] = 17.0f;
    c.mag_ref[1] = -6.5f;
    c.mag_ref[2] = -13.9f;
    c.mag_offset[2] = 3.25f;
    c.mag_soft[1] = 0.01f;
    c.p0_bias = 1e-4f;
    sd_proto_config_pack(&c, cbuf);
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG) == 0);
    CHECK(d.mode == c.mode && d.rate_hz == 100 && d.mag_ref[1] == -6.5f && d.mag_offset[2] == 3.25f);
    CHECK(d.mag_soft[1] == 0.01f && d.mag_soft[8] == 1.0f && d.p0_bias == 1e-4f);
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG - 1) == -1);
    cbuf[2] = 0;
    cbuf[3] = 0; /* rate 0 */
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG) == -1);
    sd_proto_config_pack(&c, cbuf);
    {
        float nan = 0.0f / 0.0f;
        sd_proto_put_f32(cbuf + 6, nan);
    }
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG) == -1);

    /* config frame through the parser (the board's start-up path) */
    sd_proto_config_pack(&c, cbuf);
    n = sd_proto_encode(frame, SD_PT_CONFIG, 0, 0, cbuf, SD_PL_CONFIG);
    sd_proto_parser_init(&p);
    CHECK(feed_all(&p, frame, n, &type) == 1 && type == SD_PT_CONFIG);
    CHECK(sd_proto_config_unpack(&d, p.payload, p.len) == 0 && d.mode == SD_MODE_EKF_RW);

    /* wrong length for a known type is a bad header, not a frame */
    frame[3] = SD_PL_CONFIG - 1;
    sd_proto_parser_init(&p);
    CHECK(feed_all(&p, frame, n, &type) == 0 && p.bad_headers >= 1);

    printf("test_protocol: %d checks, %d failed\n", checks, fails);
    return fails != 0;
}
