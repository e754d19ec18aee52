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
    c.gyr_noise[2] = 3.25f;
    c.p0_bias = 1e-4f;
    sd_proto_config_pack(&c, cbuf);
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG) == 0);
    CHECK(d.mode == c.mode && d.rate_hz == 100 && d.mag_ref[1] == -6.5f && d.gyr_noise[2] == 3.25f);
    CHECK(d.p0_bias == 1e-4f);
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG - 1) == SD_ERR_ARG);
    cbuf[0] = 16; /* no such mode */
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG) == SD_ERR_ARG);
    sd_proto_config_pack(&c, cbuf);
    {
        float nan = 0.0f / 0.0f;
        sd_proto_put_f32(cbuf + 6, nan);
    }
    CHECK(sd_proto_config_unpack(&d, cbuf, SD_PL_CONFIG) == SD_ERR_ARG);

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

    /* rates: Timer1 makes 4..500 Hz to 100 ppm, not 1..3 (16-bit top with
     * prescaler 64 overflows), nor 0 or above 500 */
    CHECK(!sd_proto_rate_ok(0, 16000000UL) && !sd_proto_rate_ok(1, 16000000UL));
    CHECK(!sd_proto_rate_ok(2, 16000000UL) && !sd_proto_rate_ok(3, 16000000UL));
    CHECK(sd_proto_rate_ok(4, 16000000UL) && sd_proto_rate_ok(7, 16000000UL));
    CHECK(sd_proto_rate_ok(50, 16000000UL) && sd_proto_rate_ok(500, 16000000UL));
    CHECK(!sd_proto_rate_ok(501, 16000000UL));
    /* 1 MHz: 333 Hz would be 375.4 counts at prescaler 8 -> 0.1 % off: refused */
    CHECK(!sd_proto_rate_ok(333, 1000000UL) && sd_proto_rate_ok(250, 1000000UL));

    /* calibration record: round trip, hash, whole-or-nothing */
    {
        sd_proto_calib k, e;
        uint8_t rec[SD_CAL_BYTES];
        uint16_t h0;
        sd_proto_calib_defaults(&k);
        CHECK(k.acc_matrix[0] == 1.0f && k.acc_matrix[1] == 0.0f && k.mag_matrix[8] == 1.0f);
        CHECK(k.gyr_matrix[0] == 1.0f && k.gyr_matrix[4] == 1.0f && k.gyr_matrix[8] == 1.0f &&
              k.gyr_matrix[5] == 0.0f);
        h0 = sd_proto_calib_hash(&k);
        k.gyr_offset[0] = 0.05f;
        k.acc_offset[2] = -1.2f;
        k.acc_matrix[1] = 0.01f;
        k.mag_matrix[3] = -0.3f; /* a mounting rotation: not symmetric */
        k.mag_offset[1] = 12.5f;
        k.gyr_matrix[1] = 0.007f; /* cross-axis */
        k.gyr_matrix[8] = 0.98f;
        CHECK(sd_proto_calib_hash(&k) != h0);
        sd_proto_calib_pack(&k, rec);
        CHECK(sd_proto_crc16(0xFFFF, rec, SD_CAL_BYTES) == sd_proto_calib_hash(&k));
        CHECK(sd_proto_get_f32(rec) == 0.05f && sd_proto_get_f32(rec + 4 * 16) == 12.5f);
        CHECK(sd_proto_get_f32(rec + 4 * 28) == 0.007f && sd_proto_get_f32(rec + 4 * 35) == 0.98f);
        sd_proto_calib_defaults(&e);
        CHECK(sd_proto_calib_unpack(&e, rec, SD_CAL_BYTES) == SD_RES_OK);
        CHECK(memcmp(&e, &k, sizeof(k)) == 0);
        /* short, NaN, singular: e untouched */
        sd_proto_calib_defaults(&e);
        CHECK(sd_proto_calib_unpack(&e, rec, SD_CAL_BYTES - 1) == SD_RES_BAD);
        sd_proto_put_f32(rec + 4 * 10, 0.0f / 0.0f);
        CHECK(sd_proto_calib_unpack(&e, rec, SD_CAL_BYTES) == SD_RES_BAD);
        sd_proto_calib_pack(&k, rec);
        for (i = 0; i < 3; i++) /* mag matrix row 2 = row 1: det 0 */
            sd_proto_put_f32(rec + 4 * (24 + i), sd_proto_get_f32(rec + 4 * (21 + i)));
        CHECK(sd_proto_calib_unpack(&e, rec, SD_CAL_BYTES) == SD_RES_SINGULAR);
        CHECK(sd_proto_calib_hash(&e) == h0);
        sd_proto_calib_pack(&k, rec); /* gyro matrix all zero: det 0 */
        for (i = 27; i < 36; i++)
            sd_proto_put_f32(rec + 4 * i, 0.0f);
        CHECK(sd_proto_calib_unpack(&e, rec, SD_CAL_BYTES) == SD_RES_SINGULAR);
        sd_proto_calib_pack(&k, rec); /* a NaN in the gyro matrix, the record's last float */
        sd_proto_put_f32(rec + 4 * 35, 0.0f / 0.0f);
        CHECK(sd_proto_calib_unpack(&e, rec, SD_CAL_BYTES) == SD_RES_BAD);
        CHECK(sd_proto_calib_hash(&e) == h0);
        CHECK(SD_CAL_CHUNK * SD_CAL_CHUNKS == SD_CAL_BYTES);
        CHECK(SD_PL_CALIB_ACK <= SD_PROTO_MAX_PAYLOAD);
    }

    printf("test_protocol: %d checks, %d failed\n", checks, fails);
    return fails != 0;
}
