#include "sd_protocol.h"

#include <string.h>

enum { ST_SYNC0 = 0, ST_SYNC1, ST_BODY };

uint16_t sd_proto_crc16(uint16_t crc, const uint8_t *data, size_t n)
{
    /* bitwise: no 512-byte table in the Uno's flash */
    size_t i;
    int b;
    for (i = 0; i < n; i++) {
        crc ^= (uint16_t)((uint16_t)data[i] << 8);
        for (b = 0; b < 8; b++)
            crc = (crc & 0x8000u) ? (uint16_t)((crc << 1) ^ 0x1021u) : (uint16_t)(crc << 1);
    }
    return crc;
}

void sd_proto_put_u16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)(v >> 8);
}

void sd_proto_put_u32(uint8_t *p, uint32_t v)
{
    p[0] = (uint8_t)(v & 0xFFu);
    p[1] = (uint8_t)((v >> 8) & 0xFFu);
    p[2] = (uint8_t)((v >> 16) & 0xFFu);
    p[3] = (uint8_t)(v >> 24);
}

void sd_proto_put_f32(uint8_t *p, float v)
{
    uint32_t u;
    memcpy(&u, &v, 4);
    sd_proto_put_u32(p, u);
}

uint16_t sd_proto_get_u16(const uint8_t *p)
{
    return (uint16_t)(p[0] | ((uint16_t)p[1] << 8));
}

uint32_t sd_proto_get_u32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

float sd_proto_get_f32(const uint8_t *p)
{
    uint32_t u = sd_proto_get_u32(p);
    float v;
    memcpy(&v, &u, 4);
    return v;
}

int sd_proto_payload_len(uint8_t type)
{
    switch (type) {
    case SD_PT_HELLO:
        return SD_PL_HELLO;
    case SD_PT_CONFIG:
        return SD_PL_CONFIG;
    case SD_PT_CONFIG_ACK:
        return SD_PL_CONFIG_ACK;
    case SD_PT_CALIB:
        return SD_PL_CALIB;
    case SD_PT_CALIB_ACK:
        return SD_PL_CALIB_ACK;
    case SD_PT_CMD:
        return SD_PL_CMD;
    case SD_PT_STATUS:
        return SD_PL_STATUS;
    case SD_PT_RAW:
        return SD_PL_RAW;
    case SD_PT_EST:
        return SD_PL_EST;
    default:
        return 0;
    }
}

size_t sd_proto_encode(uint8_t *out, uint8_t type, uint16_t seq, uint32_t t_us,
                       const uint8_t *payload, uint8_t len)
{
    uint16_t crc;
    if (len > SD_PROTO_MAX_PAYLOAD)
        return 0;
    out[0] = SD_PROTO_SYNC0;
    out[1] = SD_PROTO_SYNC1;
    out[2] = type;
    out[3] = len;
    sd_proto_put_u16(out + 4, seq);
    sd_proto_put_u32(out + 6, t_us);
    if (len)
        memcpy(out + SD_PROTO_HEADER, payload, len);
    crc = sd_proto_crc16(0xFFFFu, out + 2, (size_t)(SD_PROTO_HEADER - 2 + len));
    sd_proto_put_u16(out + SD_PROTO_HEADER + len, crc);
    return (size_t)(SD_PROTO_OVERHEAD + len);
}

void sd_proto_parser_init(sd_proto_parser *p)
{
    memset(p, 0, sizeof(*p));
    p->state = ST_SYNC0;
}

int sd_proto_feed(sd_proto_parser *p, uint8_t byte)
{
    switch (p->state) {
    case ST_SYNC0:
        if (byte == SD_PROTO_SYNC0)
            p->state = ST_SYNC1;
        return 0;
    case ST_SYNC1:
        if (byte == SD_PROTO_SYNC1) {
            p->state = ST_BODY;
            p->pos = 0;
            p->need = 2; /* type, len first */
        } else if (byte != SD_PROTO_SYNC0) {
            p->state = ST_SYNC0;
        }
        return 0;
    default:
        break;
    }
    p->buf[p->pos++] = byte;
    if (p->pos == 2) {
        int n = sd_proto_payload_len(p->buf[0]);
        if (n == 0 || n != p->buf[1]) {
            p->bad_headers++;
            p->state = byte == SD_PROTO_SYNC0 ? ST_SYNC1 : ST_SYNC0;
            return 0;
        }
        p->need = (uint8_t)(SD_PROTO_HEADER - 2 + n + 2);
    }
    if (p->pos < p->need)
        return 0;
    p->state = ST_SYNC0;
    {
        size_t body = (size_t)p->need - 2;
        uint16_t crc = sd_proto_crc16(0xFFFFu, p->buf, body);
        if (crc != sd_proto_get_u16(p->buf + body)) {
            p->crc_errors++;
            return 0;
        }
    }
    p->type = p->buf[0];
    p->len = p->buf[1];
    p->seq = sd_proto_get_u16(p->buf + 2);
    p->t_us = sd_proto_get_u32(p->buf + 4);
    p->payload = p->buf + 8;
    return 1;
}

void sd_proto_config_defaults(sd_proto_config *c)
{
    memset(c, 0, sizeof(*c));
    c->mode =
        SD_MODE_MEKF; /* the recommended filter; an image without it uses its own first mode */
    c->triad_method = 0;
    c->rate_hz = 50;
    /* a mid-latitude field (uT, NED); the PC should send the local one */
    c->mag_ref[0] = 20.0f;
    c->mag_ref[1] = 0.0f;
    c->mag_ref[2] = 45.0f;
}

static void put_fv(uint8_t **p, const float *v, int n)
{
    int i;
    for (i = 0; i < n; i++) {
        sd_proto_put_f32(*p, v[i]);
        *p += 4;
    }
}

static int get_fv(const uint8_t **p, float *v, int n)
{
    int i, bad = 0;
    for (i = 0; i < n; i++) {
        v[i] = sd_proto_get_f32(*p);
        *p += 4;
        if (!(v[i] == v[i] && v[i] - v[i] == 0.0f))
            bad = 1;
    }
    return bad;
}

void sd_proto_config_pack(const sd_proto_config *c, uint8_t out[SD_PL_CONFIG])
{
    uint8_t *p = out + 6;
    out[0] = c->mode;
    out[1] = c->triad_method;
    sd_proto_put_u16(out + 2, c->rate_hz);
    out[4] = c->save;
    out[5] = c->frame;
    put_fv(&p, c->mag_ref, 3);
    put_fv(&p, c->gyr_noise, 3);
    put_fv(&p, c->bias_rw, 3);
    put_fv(&p, &c->meas_var, 1);
    put_fv(&p, &c->p0, 1);
    put_fv(&p, &c->p0_bias, 1);
}

int sd_proto_config_unpack(sd_proto_config *c, const uint8_t *in, size_t len)
{
    const uint8_t *p = in + 6;
    int bad = 0;
    if (len != SD_PL_CONFIG)
        return SD_ERR_ARG;
    c->mode = in[0];
    c->triad_method = in[1];
    c->rate_hz = sd_proto_get_u16(in + 2);
    c->save = in[4];
    c->frame = in[5];
    bad |= get_fv(&p, c->mag_ref, 3);
    bad |= get_fv(&p, c->gyr_noise, 3);
    bad |= get_fv(&p, c->bias_rw, 3);
    bad |= get_fv(&p, &c->meas_var, 1);
    bad |= get_fv(&p, &c->p0, 1);
    bad |= get_fv(&p, &c->p0_bias, 1);
    if (bad || c->mode > 15 || c->triad_method > 1 || c->frame > 1)
        return SD_ERR_ARG;
    return SD_OK;
}

void sd_proto_hello_pack(const sd_proto_hello *h, uint8_t out[SD_PL_HELLO])
{
    out[0] = h->proto;
    out[1] = h->fw;
    out[2] = h->chips;
    out[3] = h->modes;
    sd_proto_put_u32(out + 4, h->f_cpu);
    sd_proto_put_f32(out + 8, h->acc_lsb);
    sd_proto_put_f32(out + 12, h->gyr_lsb);
    sd_proto_put_f32(out + 16, h->mag_lsb);
    out[20] = h->reset;
    out[21] = h->fw_flags;
    sd_proto_put_u16(out + 22, h->wdt_resets);
}

int sd_proto_hello_unpack(sd_proto_hello *h, const uint8_t *in, size_t len)
{
    if (len != SD_PL_HELLO)
        return SD_ERR_ARG;
    h->proto = in[0];
    h->fw = in[1];
    h->chips = in[2];
    h->modes = in[3];
    h->f_cpu = sd_proto_get_u32(in + 4);
    h->acc_lsb = sd_proto_get_f32(in + 8);
    h->gyr_lsb = sd_proto_get_f32(in + 12);
    h->mag_lsb = sd_proto_get_f32(in + 16);
    h->reset = in[20];
    h->fw_flags = in[21];
    h->wdt_resets = sd_proto_get_u16(in + 22);
    return SD_OK;
}

int sd_proto_rate_ok(uint16_t rate_hz, uint32_t f_cpu)
{
    /* the firmware's choice: prescaler 8 while the top fits 16 bits, else 64;
     * top = round(f / rate); error = |f / top - rate| / rate */
    uint32_t f, top, made_num;
    if (rate_hz < 4 || rate_hz > 500)
        return 0;
    f = f_cpu / 8u;
    if ((f + rate_hz / 2u) / rate_hz > 65536UL)
        f = f_cpu / 64u;
    top = (f + rate_hz / 2u) / rate_hz;
    if (top < 2 || top > 65536UL)
        return 0;
    /* |f - top * rate| / (top * rate) <= 1e-4, in integers */
    made_num = top * (uint32_t)rate_hz;
    return (uint32_t)(made_num > f ? made_num - f : f - made_num) * 10000UL <= made_num;
}

void sd_proto_calib_defaults(sd_proto_calib *c)
{
    memset(c, 0, sizeof(*c));
    c->acc_matrix[0] = c->acc_matrix[4] = c->acc_matrix[8] = 1.0f;
    c->mag_matrix[0] = c->mag_matrix[4] = c->mag_matrix[8] = 1.0f;
    c->gyr_matrix[0] = c->gyr_matrix[4] = c->gyr_matrix[8] = 1.0f;
}

void sd_proto_calib_pack(const sd_proto_calib *c, uint8_t out[SD_CAL_BYTES])
{
    uint8_t *p = out;
    put_fv(&p, c->gyr_offset, 3);
    put_fv(&p, c->acc_offset, 3);
    put_fv(&p, c->acc_matrix, 9);
    put_fv(&p, c->mag_offset, 3);
    put_fv(&p, c->mag_matrix, 9);
    put_fv(&p, c->gyr_matrix, 9);
}

static int det_ok(const float *m)
{
    /* row 0 . (row 1 x row 2), as a loop: a third of the flash of the
     * written-out form on the AVR */
    float d = 0.0f;
    int i;
    for (i = 0; i < 3; i++) {
        int j = i == 2 ? 0 : i + 1, k = i == 0 ? 2 : i - 1;
        d += m[i] * (m[3 + j] * m[6 + k] - m[3 + k] * m[6 + j]);
    }
    if (d < 0.0f)
        d = -d;
    return d >= 0.1f && d <= 10.0f;
}

int sd_proto_calib_unpack(sd_proto_calib *c, const uint8_t *in, size_t len)
{
    /* checked on the bytes first, so c is never half written (and no copy
     * of the record is needed on the board's stack): every float finite,
     * then the three matrices (at floats 6, 18, 27) */
    float m[9];
    const uint8_t *p = in;
    uint8_t i;
    if (len != SD_CAL_BYTES)
        return SD_RES_BAD;
    for (i = 0; i < SD_CAL_FLOATS / 9; i++)
        if (get_fv(&p, m, 9))
            return SD_RES_BAD;
    for (i = 0; i < 3; i++) {
        p = in + 4 * (i == 0 ? 6 : i == 1 ? 18 : 27);
        get_fv(&p, m, 9);
        if (!det_ok(m))
            return SD_RES_SINGULAR;
    }
    p = in;
    get_fv(&p, c->gyr_offset, 3);
    get_fv(&p, c->acc_offset, 3);
    get_fv(&p, c->acc_matrix, 9);
    get_fv(&p, c->mag_offset, 3);
    get_fv(&p, c->mag_matrix, 9);
    get_fv(&p, c->gyr_matrix, 9);
    return SD_RES_OK;
}

uint16_t sd_proto_calib_hash(const sd_proto_calib *c)
{
    uint8_t b[SD_CAL_BYTES];
    sd_proto_calib_pack(c, b);
    return sd_proto_crc16(0xFFFFu, b, SD_CAL_BYTES);
}

void sd_proto_status_pack(const sd_proto_status *s, uint8_t out[SD_PL_STATUS])
{
    out[0] = s->cfg_src;
    out[1] = s->cal_src;
    sd_proto_put_u16(out + 2, s->cal_hash);
    out[4] = s->gyr_cal;
    out[5] = s->reset;
    sd_proto_put_u16(out + 6, s->wdt_resets);
    sd_proto_put_u16(out + 8, s->late);
    sd_proto_put_u16(out + 10, s->skipped);
    sd_proto_put_u16(out + 12, s->rx_crc);
    sd_proto_put_u16(out + 14, s->rx_bad);
    sd_proto_put_u16(out + 16, s->i2c_err);
    sd_proto_put_u16(out + 18, s->bus_recoveries);
    out[20] = s->chunk;
    memcpy(out + 21, s->data, SD_CAL_CHUNK);
}
