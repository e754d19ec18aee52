#include "imu_models.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_ioport.h"
#include "avr_twi.h"

#include "sen10724_board.h"

#define G0 9.80665
#define DEG (M_PI / 180.0)

/* ---- trajectory ------------------------------------------------------ */

static const char *COLS[10] = {"t",     "gyr_x", "gyr_y", "gyr_z", "acc_x",
                               "acc_y", "acc_z", "mag_x", "mag_y", "mag_z"};

int traj_load(traj_t *tr, const char *path)
{
    FILE *f = fopen(path, "r");
    char *line = NULL;
    size_t cap = 0, alloc = 0;
    int idx[10], ncol = 0, i;
    memset(tr, 0, sizeof(*tr));
    if (!f) {
        fprintf(stderr, "hil_sim: cannot open %s\n", path);
        return -1;
    }
    /* '# key: value' lines before the column names (io/header.py) carry no samples */
    while (getline(&line, &cap, f) >= 0 && line[0] == '#')
        ;
    if (ferror(f) || feof(f) || line == NULL || line[0] == '#') {
        fprintf(stderr, "hil_sim: %s is empty\n", path);
        fclose(f);
        return -1;
    }
    for (i = 0; i < 10; i++)
        idx[i] = -1;
    {
        char *save = NULL, *tok = strtok_r(line, ",\r\n", &save);
        for (; tok; tok = strtok_r(NULL, ",\r\n", &save), ncol++)
            for (i = 0; i < 10; i++)
                if (strcmp(tok, COLS[i]) == 0)
                    idx[i] = ncol;
    }
    for (i = 0; i < 10; i++)
        if (idx[i] < 0) {
            fprintf(stderr, "hil_sim: %s has no column %s\n", path, COLS[i]);
            fclose(f);
            free(line);
            return -1;
        }
    while (getline(&line, &cap, f) > 0) {
        double v[64];
        int k = 0;
        char *p = line, *end;
        while (k < 64 && k < ncol) {
            v[k] = strtod(p, &end);
            if (end == p)
                v[k] = NAN;
            k++;
            p = strchr(end, ',');
            if (!p)
                break;
            p++;
        }
        if (k <= idx[0])
            continue;
        if (tr->n == alloc) {
            alloc = alloc ? 2 * alloc : 4096;
            tr->t = realloc(tr->t, alloc * sizeof(double));
            tr->gyr = realloc(tr->gyr, 3 * alloc * sizeof(double));
            tr->acc = realloc(tr->acc, 3 * alloc * sizeof(double));
            tr->mag = realloc(tr->mag, 3 * alloc * sizeof(double));
        }
        tr->t[tr->n] = v[idx[0]];
        for (i = 0; i < 3; i++) {
            tr->gyr[3 * tr->n + i] = idx[1 + i] < k ? v[idx[1 + i]] : NAN;
            tr->acc[3 * tr->n + i] = idx[4 + i] < k ? v[idx[4 + i]] : NAN;
            tr->mag[3 * tr->n + i] = idx[7 + i] < k ? v[idx[7 + i]] : NAN;
        }
        tr->n++;
    }
    free(line);
    fclose(f);
    if (tr->n < 2) {
        fprintf(stderr, "hil_sim: %s has fewer than 2 samples\n", path);
        return -1;
    }
    return 0;
}

void traj_sample(traj_t *tr, double t, double out[9])
{
    size_t k = tr->cursor;
    double a;
    int i;
    if (t <= tr->t[0]) {
        k = 0;
        a = 0.0;
    } else if (t >= tr->t[tr->n - 1]) {
        k = tr->n - 2;
        a = 1.0;
    } else {
        if (k >= tr->n - 1 || tr->t[k] > t)
            k = 0;
        while (tr->t[k + 1] < t)
            k++;
        a = (t - tr->t[k]) / (tr->t[k + 1] - tr->t[k]);
    }
    tr->cursor = k;
    for (i = 0; i < 3; i++) {
        out[i] = tr->gyr[3 * k + i] + a * (tr->gyr[3 * (k + 1) + i] - tr->gyr[3 * k + i]);
        out[3 + i] = tr->acc[3 * k + i] + a * (tr->acc[3 * (k + 1) + i] - tr->acc[3 * k + i]);
        out[6 + i] = tr->mag[3 * k + i] + a * (tr->mag[3 * (k + 1) + i] - tr->mag[3 * k + i]);
    }
}

/* ---- imperfections ------------------------------------------------------ */

static double rnd_u(uint64_t *s) /* xorshift64*, uniform in [0, 1) */
{
    *s ^= *s >> 12;
    *s ^= *s << 25;
    *s ^= *s >> 27;
    return (double)((*s * 2685821657736338717ULL) >> 11) * (1.0 / 9007199254740992.0);
}

static double rnd_pm(uint64_t *s, double a) /* uniform in [-a, a] */
{
    return a * (2.0 * rnd_u(s) - 1.0);
}

static double rnd_n(uint64_t *s) /* standard normal (Box-Muller) */
{
    double u = rnd_u(s), v = rnd_u(s);
    return sqrt(-2.0 * log(u > 1e-300 ? u : 1e-300)) * cos(2.0 * M_PI * v);
}

/* chip offset from a body-frame figure: b_chip = M^T b_body */
static void body_to_chip(const int m[3][3], const double b[3], double out[3])
{
    for (int i = 0; i < 3; i++)
        out[i] = m[0][i] * b[0] + m[1][i] * b[1] + m[2][i] * b[2];
}

static void sens(double s[3][3], uint64_t *r, double tol, double cross)
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            s[i][j] = i == j ? 1.0 + rnd_pm(r, tol) : rnd_pm(r, cross);
}

static void eye(double s[3][3])
{
    for (int i = 0; i < 3; i++)
        for (int j = 0; j < 3; j++)
            s[i][j] = i == j;
}

int imu_imperf_preset(imu_imperf *im, const char *preset, uint64_t seed)
{
    uint64_t r = seed * 0x9E3779B97F4A7C15ULL + 0x2545F4914F6CDD1DULL;
    int i;
    memset(im, 0, sizeof(*im));
    eye(im->gyr_s);
    eye(im->acc_s);
    eye(im->mag_s);
    eye(im->mag_soft);
    im->temp_c = 25.0;
    im->rng = r | 1;
    if (!strcmp(preset, "ideal"))
        return 0;
    /* datasheet figures (typical column where there is one):
     * ITG-3200: sensitivity +-6 % initial tolerance, cross-axis +-2 %,
     *   ZRO initial tolerance +-40 deg/s, total rms noise 0.38 deg/s (100 Hz);
     * ADXL345: 0 g offset X/Y +-150 mg, Z +-250 mg (limits), full-resolution
     *   scale 3.5..4.3 mg/LSB (+-10 %), cross-axis +-1 %, noise ~0.75 LSB rms X/Y,
     *   1.1 LSB Z (at 100 Hz; modelled as 1 LSB = 3.9 mg on every axis);
     * HMC5883L: gain tolerance ~ +-5 % (self-test limits), cross-axis +-0.2 %
     *   FS, noise floor 2 mG (0.2 uT). */
    im->noise_gyr = 0.38 * DEG;
    im->noise_acc = 0.0039 * G0;
    im->noise_mag = 0.2;
    if (!strcmp(preset, "published")) {
        /* a real board's offsets, body frame; sensitivity and cross-axis
         * drawn at the typical values (a third of the limits above) */
        static const double gyr_dps[3] = {-2.9, 6.7, -1.3}, acc_mg[3] = {-25, 42, -125};
        double b[3];
        for (i = 0; i < 3; i++)
            b[i] = gyr_dps[i] * DEG;
        body_to_chip(MOUNT_GYR, b, im->gyr_zro);
        for (i = 0; i < 3; i++)
            b[i] = acc_mg[i] * 1e-3 * G0;
        body_to_chip(MOUNT_ACC, b, im->acc_off);
        sens(im->gyr_s, &r, 0.02, 0.007);
        sens(im->acc_s, &r, 0.01, 0.003);
        sens(im->mag_s, &r, 0.01, 0.002);
        return 0;
    }
    if (!strcmp(preset, "datasheet")) {
        for (i = 0; i < 3; i++)
            im->gyr_zro[i] = rnd_pm(&r, 40.0 * DEG);
        for (i = 0; i < 3; i++)
            im->acc_off[i] = rnd_pm(&r, (i == 2 ? 0.250 : 0.150) * G0);
        sens(im->gyr_s, &r, 0.06, 0.02);
        sens(im->acc_s, &r, 0.10, 0.01);
        sens(im->mag_s, &r, 0.05, 0.002);
        /* board-level iron: a few uT of hard iron, a few % of soft iron */
        for (i = 0; i < 3; i++)
            im->mag_hard[i] = rnd_pm(&r, 8.0);
        sens(im->mag_soft, &r, 0.03, 0.02);
        for (i = 0; i < 3; i++) /* symmetric, as induced magnetisation is */
            for (int j = 0; j < i; j++)
                im->mag_soft[i][j] = im->mag_soft[j][i];
        return 0;
    }
    return -1;
}

/* v_chip = M^T v_body, then out = S v_chip + off + noise */
static void to_chip(const int m[3][3], double s[3][3], const double off[3], double noise,
                    uint64_t *r, const double body[3], double out[3])
{
    double c[3];
    body_to_chip(m, body, c);
    for (int i = 0; i < 3; i++)
        out[i] = s[i][0] * c[0] + s[i][1] * c[1] + s[i][2] * c[2] + (off ? off[i] : 0) +
                 (noise > 0 ? noise * rnd_n(r) : 0);
}

/* ---- helpers ----------------------------------------------------------- */

/* Time of the chip's latest conversion at or before t (free-running ODR). */
static double odr_tick(double t, double odr)
{
    return odr > 0 ? floor(t * odr) / odr : t;
}

static int16_t quantise(imu_chip *c, double v, double lsb, int lo, int hi)
{
    double n = floor(v / lsb + 0.5);
    if (!(n == n))
        n = 0;
    if (n < lo || n > hi)
        c->saturated++;
    if (n < lo)
        n = lo;
    if (n > hi)
        n = hi;
    return (int16_t)n;
}

static uint8_t ptr_inc(imu_chip *c, uint8_t p)
{
    (void)c;
    return (uint8_t)((p + 1) & 63);
}

static uint8_t reg_plain(imu_chip *c, uint8_t p)
{
    return c->regs[p & 63];
}

/* ---- ADXL345 ----------------------------------------------------------- */

static void adxl_latch(imu_chip *c, imu_bus *bus, double t)
{
    static const double odr_tab[16] = {0.10, 0.20, 0.39, 0.78, 1.56, 3.13, 6.25, 12.5,
                                       25,   50,   100,  200,  400,  800,  1600, 3200};
    double s[9], a[3], lsb;
    uint8_t fmt = c->regs[0x31];
    int range = fmt & 3, lim, i;
    if (!(c->regs[0x2D] & 0x08)) { /* standby: no conversions */
        memset(c->regs + 0x32, 0, 6);
        return;
    }
    traj_sample(bus->tr, bus->t0 + odr_tick(t, odr_tab[c->regs[0x2C] & 15]), s);
    to_chip(MOUNT_ACC, bus->im.acc_s, bus->im.acc_off, bus->im.noise_acc, &bus->im.rng, s + 3, a);
    if (fmt & 0x08) { /* full resolution: 3.9 mg/LSB, 10..13 bits */
        lsb = BOARD_ADXL_LSB_G * G0;
        lim = 512 << range;
    } else { /* 10 bits over +-2/4/8/16 g */
        lsb = (4.0 * (1 << range) / 1024.0) * G0;
        lim = 512;
    }
    for (i = 0; i < 3; i++) {
        int16_t v = quantise(c, a[i], lsb, -lim, lim - 1);
        c->regs[0x32 + 2 * i] = (uint8_t)(v & 0xFF);
        c->regs[0x33 + 2 * i] = (uint8_t)((uint16_t)v >> 8);
    }
}

/* ---- ITG-3200 ---------------------------------------------------------- */

#define ITG_DLPF_FS 0x16
#define ITG_PWR_MGM 0x3E
static void itg_defaults(imu_chip *c)
{
    memset(c->regs, 0, sizeof(c->regs));
    c->regs[0x00] = BOARD_ITG_WHO_AM_I;
}

static void itg_latch(imu_chip *c, imu_bus *bus, double t)
{
    double s[9], w[3], fint = (c->regs[ITG_DLPF_FS] & 7) ? 1000.0 : 8000.0;
    double odr = fint / (c->regs[0x15] + 1.0);
    uint8_t pm = c->regs[ITG_PWR_MGM];
    int i;
    /* TEMP_OUT: -13200 LSB at 35 degC, 280 LSB/degC (datasheet) */
    int16_t temp = (int16_t)floor(-13200.0 + 280.0 * (bus->im.temp_c - 35.0) + 0.5);
    c->regs[0x1B] = (uint8_t)((uint16_t)temp >> 8);
    c->regs[0x1C] = (uint8_t)(temp & 0xFF);
    if (pm & 0x40) /* SLEEP: no conversions, the registers keep their last values */
        return;
    traj_sample(bus->tr, bus->t0 + odr_tick(t, odr), s);
    to_chip(MOUNT_GYR, bus->im.gyr_s, bus->im.gyr_zro, bus->im.noise_gyr, &bus->im.rng, s, w);
    for (i = 0; i < 3; i++) {
        int16_t v;
        if (pm & (0x20 >> i)) /* STBY_XG / YG / ZG: that axis stands still */
            continue;
        /* FS_SEL = 3 is the only specified range (14.375 LSB/(deg/s)); the
         * datasheet calls 0..2 reserved: no usable output (zeros here) */
        v = ((c->regs[ITG_DLPF_FS] >> 3) & 3) == 3
                ? quantise(c, w[i] / DEG, BOARD_ITG_LSB_DPS, -32768, 32767)
                : 0;
        c->regs[0x1D + 2 * i] = (uint8_t)((uint16_t)v >> 8);
        c->regs[0x1E + 2 * i] = (uint8_t)(v & 0xFF);
    }
    c->regs[0x1A] = 0x01; /* RAW_DATA_RDY */
}

static void itg_wrote(imu_chip *c, imu_bus *bus, uint8_t reg, double t)
{
    (void)bus;
    (void)t;
    if (reg == ITG_PWR_MGM && (c->regs[ITG_PWR_MGM] & 0x80)) /* H_RESET */
        itg_defaults(c);
}

/* ---- HMC5883L ---------------------------------------------------------- */

static void hmc_latch(imu_chip *c, imu_bus *bus, double t)
{
    static const double gain_tab[8] = {1370, 1090, 820, 660, 440, 390, 330, 230}; /* LSB/G */
    static const double odr_tab[8] = {0.75, 1.5, 3, 7.5, 15, 30, 75, 75};
    static const int order[3] = {0, 2, 1}; /* registers hold X, Z, Y */
    double s[9], m[3], mb[3], tc, lsb = 100.0 / gain_tab[c->regs[1] >> 5];
    int i;
    if ((c->regs[2] & 3) != 0) /* single (done at once here) or idle: no new data */
        return;
    /* continuous mode: the first conversion lands 2 / f_DO after the mode
     * write; until then the data registers hold their reset value and RDY is 0 */
    if (t < c->t_ready)
        return;
    tc = odr_tick(t, odr_tab[(c->regs[0] >> 2) & 7]);
    if (tc <= c->t_conv) /* no conversion since the last one latched */
        return;
    c->t_conv = tc;
    traj_sample(bus->tr, bus->t0 + tc, s);
    for (i = 0; i < 3; i++) /* board iron, body frame */
        mb[i] = bus->im.mag_soft[i][0] * s[6] + bus->im.mag_soft[i][1] * s[7] +
                bus->im.mag_soft[i][2] * s[8] + bus->im.mag_hard[i];
    to_chip(MOUNT_MAG, bus->im.mag_s, NULL, bus->im.noise_mag, &bus->im.rng, mb, m);
    for (i = 0; i < 3; i++) {
        double v = m[order[i]];
        double n = floor(v / lsb + 0.5);
        /* out of range (or NaN, never cast to int): the chip's overflow code */
        int16_t q = (n >= -2048 && n <= 2047) ? (int16_t)n : -4096;
        if (q == -4096)
            c->saturated++;
        c->regs[3 + 2 * i] = (uint8_t)((uint16_t)q >> 8);
        c->regs[4 + 2 * i] = (uint8_t)(q & 0xFF);
    }
    c->regs[9] |= 0x01; /* RDY */
}

/* HMC5883L rev. E: "the register pointer will be incremented by 1
 * automatically after the current register has been read"; addresses past
 * 12 are invalid and read as 0 */
static uint8_t hmc_next(imu_chip *c, uint8_t p)
{
    (void)c;
    return (uint8_t)(p + 1);
}

static uint8_t hmc_read(imu_chip *c, uint8_t p)
{
    uint8_t v = p <= 12 ? c->regs[p] : 0;
    if (p == 8) /* the last data register: RDY clears until the next conversion */
        c->regs[9] &= (uint8_t)~0x01;
    return v;
}

static void hmc_wrote(imu_chip *c, imu_bus *bus, uint8_t reg, double t)
{
    static const double odr_tab[8] = {0.75, 1.5, 3, 7.5, 15, 30, 75, 75};
    (void)bus;
    if (reg == 2 && (c->regs[2] & 3) == 0) {
        c->t_ready = t + 2.0 / odr_tab[(c->regs[0] >> 2) & 7];
        c->t_conv = -1.0;
    }
}

/* ---- bus --------------------------------------------------------------- */

/* SCL period in CPU cycles: f_SCL = F_CPU / (16 + 2 TWBR 4^TWPS) */
static uint64_t bit_cycles(avr_t *avr)
{
    return 16u + 2u * (uint64_t)avr->data[0xB8] * (1u << (2 * (avr->data[0xB9] & 3)));
}

static void hold_until(imu_bus *bus, uint64_t end)
{
    if (bus->avr->cycle < end) {
        bus->held_cycles += end - bus->avr->cycle;
        bus->avr->cycle = end;
    }
}

static int answers(imu_bus *bus, imu_chip *c, double now)
{
    if (c->absent || bus->stuck)
        return 0;
    if (now >= c->nack_t0 && now < c->nack_t1) {
        c->nacked++;
        return 0;
    }
    return 1;
}

static void twi_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    imu_bus *bus = param;
    avr_twi_msg_irq_t v;
    double now = (double)bus->avr->cycle / bus->avr->frequency;
    int i;
    (void)irq;
    v.u.v = value;
    /* the master issues each step by a TWCR write, which is where we are:
     * hold the CPU for the step's bits (a polling master waits as long for
     * TWINT; simavr adds its own few cycles on top) */
    if (bus->real_timing)
        hold_until(bus,
                   bus->avr->cycle + bit_cycles(bus->avr) *
                                         ((v.u.twi.msg & TWI_COND_START ? 10 : 0) +
                                          (v.u.twi.msg & (TWI_COND_WRITE | TWI_COND_READ) ? 9 : 0) +
                                          (v.u.twi.msg & TWI_COND_STOP ? 1 : 0)));
    if (v.u.twi.msg & TWI_COND_STOP) {
        bus->bits++;
        if (bus->in_transfer)
            bus->sim_cycles += bus->avr->cycle - bus->start_cycle;
        bus->in_transfer = 0;
        for (i = 0; i < 3; i++)
            bus->chips[i].selected = bus->chips[i].reading = 0;
    }
    if (v.u.twi.msg & TWI_COND_START) {
        bus->bits += 1 + 9; /* (repeated) START, address byte + ACK */
        bus->bytes++;
        if (!bus->in_transfer) {
            bus->transfers++;
            bus->start_cycle = bus->avr->cycle;
            bus->in_transfer = 1;
        }
        for (i = 0; i < 3; i++) {
            imu_chip *c = &bus->chips[i];
            c->selected = (v.u.twi.addr >> 1) == c->addr && answers(bus, c, now);
            c->reading = 0;
            if (c->selected) {
                c->got_ptr = 0;
                if (v.u.twi.addr & 1) { /* read: a burst sees one conversion */
                    c->latch(c, bus, now);
                    c->reading = 1;
                }
                avr_raise_irq(bus->irq + TWI_IRQ_INPUT,
                              avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
            }
        }
    }
    if (v.u.twi.msg & (TWI_COND_WRITE | TWI_COND_READ)) {
        bus->bits += 9;
        bus->bytes++;
    }
    for (i = 0; i < 3; i++) {
        imu_chip *c = &bus->chips[i];
        if (!c->selected)
            continue;
        if (v.u.twi.msg & TWI_COND_WRITE) {
            avr_raise_irq(bus->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, c->addr << 1, 1));
            if (!c->got_ptr) {
                c->ptr = v.u.twi.data;
                c->got_ptr = 1;
            } else {
                uint8_t reg = c->ptr;
                /* identity and data registers are read-only */
                if (reg < 64 && !(c->addr == BOARD_HMC_ADDR && reg >= 3) &&
                    !(c->addr != BOARD_HMC_ADDR && reg == 0)) {
                    c->regs[reg] = v.u.twi.data;
                    if (c->wrote)
                        c->wrote(c, bus, reg, now);
                }
                c->writes++;
                c->ptr = c->next_ptr(c, c->ptr);
            }
        }
        if (v.u.twi.msg & TWI_COND_READ) {
            uint8_t d = c->read_reg(c, c->ptr);
            c->reads++;
            c->ptr = c->next_ptr(c, c->ptr);
            avr_raise_irq(bus->irq + TWI_IRQ_INPUT,
                          avr_twi_irq_msg(TWI_COND_READ, (uint8_t)((c->addr << 1) | 1), d));
        }
    }
}

void imu_bus_stick(imu_bus *bus, int clocks)
{
    bus->stuck = clocks < 1 ? 1 : (clocks > 9 ? 9 : clocks);
    bus->scl_clocks = 0;
    avr_raise_irq(bus->sda_pin, 0);
}

const char *imu_bus_mcu_reset(imu_bus *bus)
{
    const char *held = NULL;
    for (int i = 0; i < 3; i++) {
        imu_chip *c = &bus->chips[i];
        if (c->selected && c->reading) { /* sending a byte: a 0 bit on SDA */
            imu_bus_stick(bus, 9 - (int)(c->reads % 8));
            held = c->name;
        }
        c->selected = c->reading = 0;
    }
    bus->in_transfer = 0;
    /* the chips keep their registers (they are not reset with the MCU) */
    return held;
}

void imu_bus_poll(imu_bus *bus)
{
    avr_t *avr = bus->avr;
    int scl;
    if (!bus->stuck)
        return;
    /* while the TWI is on it owns the pins (and a START cannot go out);
     * off, SCL is low only when driven low: output and PORT bit 0 */
    if (avr->data[0xBC] & 0x04) /* TWCR.TWEN */
        scl = 1;
    else
        scl = !((avr->data[0x27] & 0x20) && !(avr->data[0x28] & 0x20)); /* DDRC5, PORTC5 */
    if (scl && !bus->scl_level && ++bus->scl_clocks >= (uint32_t)bus->stuck) {
        bus->stuck = 0; /* its byte is out, the master's NACK ends the read */
        bus->stuck_cleared_cycle = avr->cycle;
        avr_raise_irq(bus->sda_pin, 1);
    }
    bus->scl_level = scl;
}

static const char *irq_names[2] = {"8>imu.out", "32<imu.in"};

void imu_bus_init(imu_bus *bus, avr_t *avr, traj_t *tr, const imu_imperf *im)
{
    imu_chip *c;
    memset(bus, 0, sizeof(*bus));
    bus->avr = avr;
    bus->tr = tr;
    if (im)
        bus->im = *im;
    else
        imu_imperf_preset(&bus->im, "ideal", 0);
    c = &bus->chips[0];
    c->name = "ADXL345";
    c->addr = BOARD_ADXL_ADDR;
    c->regs[0x00] = BOARD_ADXL_DEVID;
    c->regs[0x2C] = 0x0A;
    c->latch = adxl_latch;
    c->next_ptr = ptr_inc;
    c->read_reg = reg_plain;
    c = &bus->chips[1];
    c->name = "ITG-3200";
    c->addr = BOARD_ITG_ADDR;
    itg_defaults(c);
    c->latch = itg_latch;
    c->next_ptr = ptr_inc;
    c->read_reg = reg_plain;
    c->wrote = itg_wrote;
    c = &bus->chips[2];
    c->name = "HMC5883L";
    c->addr = BOARD_HMC_ADDR;
    c->regs[0] = 0x10;
    c->regs[1] = 0x20;
    c->regs[2] = 0x01;
    c->regs[10] = 'H';
    c->regs[11] = '4';
    c->regs[12] = '3';
    c->t_conv = -1.0;
    c->latch = hmc_latch;
    c->next_ptr = hmc_next;
    c->read_reg = hmc_read;
    c->wrote = hmc_wrote;
    bus->t0 = tr ? tr->t[0] : 0.0;
    bus->irq = avr_alloc_irq(&avr->irq_pool, 0, 2, irq_names);
    avr_irq_register_notify(bus->irq + TWI_IRQ_OUTPUT, twi_hook, bus);
    avr_connect_irq(bus->irq + TWI_IRQ_INPUT,
                    avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
    avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
                    bus->irq + TWI_IRQ_OUTPUT);
    bus->real_timing = 1;
    /* the stick's pull-ups: SDA (PC4) and SCL (PC5) high when released */
    bus->sda_pin = avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), 4);
    avr_raise_irq(bus->sda_pin, 1);
    avr_raise_irq(avr_io_getirq(avr, AVR_IOCTL_IOPORT_GETIRQ('C'), 5), 1);
    bus->scl_level = 1;
    for (int i = 0; i < 3; i++)
        bus->chips[i].nack_t0 = bus->chips[i].nack_t1 = -1;
}
