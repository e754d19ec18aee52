/* Byte vectors of the C protocol code for the Python decoder's agreement test
 * (tests/python/test_protocol.py builds this with the system cc):
 *   proto_vectors frames          HELLO, CONFIG_ACK, CALIB_ACK, STATUS, EST frames, hex, one a line
 *   proto_vectors calib HEX       unpack a 144-byte record: "result hash"
 *   proto_vectors config HEX      unpack a CONFIG payload: "ok mode rate" or "bad"
 *   proto_vectors rates           the accepted rates 1..600, space separated */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "sd_protocol.h"

static void hex(const uint8_t *b, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++)
        printf("%02x", b[i]);
    printf("\n");
}

static size_t unhex(const char *s, uint8_t *out, size_t max)
{
    size_t n = 0;
    while (s[0] && s[1] && n < max) {
        unsigned v;
        if (sscanf(s, "%2x", &v) != 1)
            break;
        out[n++] = (uint8_t)v;
        s += 2;
    }
    return n;
}

static void frames(void)
{
    uint8_t pl[SD_PROTO_MAX_PAYLOAD], f[SD_PROTO_MAX_FRAME];
    sd_proto_hello h = {SD_PROTO_VERSION,
                        2,
                        7,
                        0x0F,
                        16000000UL,
                        0.0382f,
                        0.00121f,
                        0.0917f,
                        SD_RST_WATCHDOG | SD_RST_EXTERNAL,
                        0,
                        3};
    sd_proto_config c;
    sd_proto_calib k;
    sd_proto_status s;
    int i;
    sd_proto_hello_pack(&h, pl);
    hex(f, sd_proto_encode(f, SD_PT_HELLO, 1, 1000, pl, SD_PL_HELLO));
    sd_proto_config_defaults(&c);
    c.rate_hz = 40;
    c.mag_ref[1] = -6.5f;
    c.p0 = 0.25f;
    pl[0] = SD_CFG_FRAME;
    pl[1] = SD_RES_OK;
    sd_proto_config_pack(&c, pl + 2);
    hex(f, sd_proto_encode(f, SD_PT_CONFIG_ACK, 2, 2000, pl, SD_PL_CONFIG_ACK));
    sd_proto_calib_defaults(&k);
    for (i = 0; i < 3; i++) {
        k.gyr_offset[i] = 0.01f * (float)(i + 1);
        k.acc_offset[i] = -0.2f * (float)i;
        k.mag_offset[i] = 5.0f - (float)i;
    }
    k.acc_matrix[4] = 1.02f;
    k.mag_matrix[1] = 0.2f; /* not symmetric */
    k.gyr_matrix[2] = -0.006f;
    k.gyr_matrix[4] = 1.015f;
    pl[0] = SD_RES_OK;
    pl[1] = SD_CAL_HOST;
    sd_proto_put_u16(pl + 2, sd_proto_calib_hash(&k));
    sd_proto_calib_pack(&k, pl + 4);
    hex(f, sd_proto_encode(f, SD_PT_CALIB_ACK, 3, 3000, pl, SD_PL_CALIB_ACK));
    memset(&s, 0, sizeof(s));
    s.cfg_src = SD_CFG_EEPROM;
    s.cal_src = SD_CAL_HOST;
    s.cal_hash = sd_proto_calib_hash(&k);
    s.gyr_cal = SD_GYR_CAL_STARTUP;
    s.reset = SD_RST_WATCHDOG;
    s.wdt_resets = 3;
    s.late = 11;
    s.skipped = 2;
    s.rx_crc = 4;
    s.rx_bad = 5;
    s.i2c_err = 6;
    s.bus_recoveries = 1;
    s.chunk = 2;
    {
        uint8_t rec[SD_CAL_BYTES];
        sd_proto_calib_pack(&k, rec);
        memcpy(s.data, rec + 2 * SD_CAL_CHUNK, SD_CAL_CHUNK); /* chunk 2 */
    }
    sd_proto_status_pack(&s, pl);
    hex(f, sd_proto_encode(f, SD_PT_STATUS, 4, 4000, pl, SD_PL_STATUS));
    /* EST as the firmware lays it out (strapdown_imu.ino loop) */
    memset(pl, 0, SD_PL_EST);
    pl[0] = SD_ST_MAG_OVF;
    pl[1] = 0x10;
    pl[2] = SD_MODE_MEKF;
    sd_proto_put_u16(pl + 3, 7);
    sd_proto_put_u16(pl + 5, 8123);
    for (i = 0; i < 9; i++)
        sd_proto_put_u16(pl + 7 + 2 * i, (uint16_t)(int16_t)(100 * i - 400));
    for (i = 0; i < 4; i++)
        sd_proto_put_f32(pl + 25 + 4 * i, 0.5f);
    pl[41] = (uint8_t)(SD_CAL_EEPROM | (SD_GYR_CAL_REST << 2));
    sd_proto_put_u16(pl + 42, 0xBEEF);
    sd_proto_put_u16(pl + 44, (uint16_t)(int16_t)-37);
    sd_proto_put_u16(pl + 46, 12);
    sd_proto_put_u16(pl + 48, (uint16_t)(int16_t)-1);
    hex(f, sd_proto_encode(f, SD_PT_EST, 5, 5000, pl, SD_PL_EST));
}

int main(int argc, char **argv)
{
    uint8_t b[256];
    size_t n;
    if (argc == 2 && !strcmp(argv[1], "frames")) {
        frames();
    } else if (argc == 3 && !strcmp(argv[1], "calib")) {
        sd_proto_calib k;
        int r;
        sd_proto_calib_defaults(&k);
        n = unhex(argv[2], b, sizeof(b));
        r = sd_proto_calib_unpack(&k, b, n);
        printf("%d %04x\n", r, sd_proto_calib_hash(&k));
    } else if (argc == 3 && !strcmp(argv[1], "config")) {
        sd_proto_config c;
        n = unhex(argv[2], b, sizeof(b));
        if (sd_proto_config_unpack(&c, b, n) == 0)
            printf("ok %d %d %g\n", c.mode, c.rate_hz, (double)c.mag_ref[2]);
        else
            printf("bad\n");
    } else if (argc == 2 && !strcmp(argv[1], "rates")) {
        int r;
        for (r = 1; r <= 600; r++)
            if (sd_proto_rate_ok((uint16_t)r, 16000000UL))
                printf("%d ", r);
        printf("\n");
    } else {
        fprintf(stderr, "usage: proto_vectors frames|calib HEX|config HEX|rates\n");
        return 2;
    }
    return 0;
}
