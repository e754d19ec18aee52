#include "imu_models.h"

#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_twi.h"

#define G0 9.80665
#define DEG (M_PI / 180.0)

/* ---- trajectory ------------------------------------------------------ */

static const char *COLS[10] = {"t", "gyr_x", "gyr_y", "gyr_z", "acc_x", "acc_y", "acc_z",
                               "mag_x", "mag_y", "mag_z"};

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
    if (getline(&line, &cap, f) < 0) {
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

/* ---- ADXL345 ----------------------------------------------------------- */

static void adxl_latch(imu_chip *c, traj_t *tr, double t)
{
    static const double odr_tab[16] = {0.10, 0.20, 0.39, 0.78, 1.56, 3.13, 6.25, 12.5,
                                       25, 50, 100, 200, 400, 800, 1600, 3200};
    double s[9], lsb;
    uint8_t fmt = c->regs[0x31];
    int range = fmt & 3, lim, i;
    if (!(c->regs[0x2D] & 0x08)) { /* standby: no conversions */
        memset(c->regs + 0x32, 0, 6);
        return;
    }
    traj_sample(tr, c->t0 + odr_tick(t, odr_tab[c->regs[0x2C] & 15]), s);
    if (fmt & 0x08) { /* full resolution: 3.9 mg/LSB, 10..13 bits */
        lsb = 0.0039 * G0;
        lim = 512 << range;
    } else { /* 10 bits over +-2/4/8/16 g */
        lsb = (4.0 * (1 << range) / 1024.0) * G0;
        lim = 512;
    }
    for (i = 0; i < 3; i++) {
        int16_t v = quantise(c, s[3 + i], lsb, -lim, lim - 1);
        c->regs[0x32 + 2 * i] = (uint8_t)(v & 0xFF);
        c->regs[0x33 + 2 * i] = (uint8_t)((uint16_t)v >> 8);
    }
}

/* ---- ITG-3200 ---------------------------------------------------------- */

static void itg_latch(imu_chip *c, traj_t *tr, double t)
{
    double s[9], fint = (c->regs[0x16] & 7) ? 1000.0 : 8000.0;
    double odr = fint / (c->regs[0x15] + 1.0);
    int i;
    traj_sample(tr, c->t0 + odr_tick(t, odr), s);
    for (i = 0; i < 3; i++) {
        /* FS_SEL = 3 is the only valid range: 14.375 LSB/(deg/s) */
        int16_t v = quantise(c, s[i], DEG / 14.375, -32768, 32767);
        c->regs[0x1D + 2 * i] = (uint8_t)((uint16_t)v >> 8);
        c->regs[0x1E + 2 * i] = (uint8_t)(v & 0xFF);
    }
    c->regs[0x1B] = 0xF2; /* temperature: plausible constant */
    c->regs[0x1C] = 0x00;
    c->regs[0x1A] = 0x01; /* RAW_DATA_RDY */
}

/* ---- HMC5883L ---------------------------------------------------------- */

static void hmc_latch(imu_chip *c, traj_t *tr, double t)
{
    static const double gain_tab[8] = {1370, 1090, 820, 660, 440, 390, 330, 230}; /* LSB/G */
    static const double odr_tab[8] = {0.75, 1.5, 3, 7.5, 15, 30, 75, 75};
    static const int order[3] = {0, 2, 1}; /* registers hold X, Z, Y */
    double s[9], lsb = 100.0 / gain_tab[c->regs[1] >> 5];
    int i;
    if ((c->regs[2] & 3) >= 2) /* idle */
        return;
    traj_sample(tr, c->t0 + odr_tick(t, odr_tab[(c->regs[0] >> 2) & 7]), s);
    for (i = 0; i < 3; i++) {
        double v = s[6 + order[i]];
        double n = floor(v / lsb + 0.5);
        /* out of range (or NaN, never cast to int): the chip's overflow code */
        int16_t q = (n >= -2048 && n <= 2047) ? (int16_t)n : -4096;
        if (q == -4096)
            c->saturated++;
        c->regs[3 + 2 * i] = (uint8_t)((uint16_t)q >> 8);
        c->regs[4 + 2 * i] = (uint8_t)(q & 0xFF);
    }
    c->regs[9] = 0x01; /* RDY */
}

static uint8_t hmc_next(imu_chip *c, uint8_t p)
{
    (void)c;
    if (p == 8)
        return 3; /* the data registers wrap for repeated burst reads */
    if (p >= 12)
        return 0;
    return (uint8_t)(p + 1);
}

/* ---- bus --------------------------------------------------------------- */

static void twi_hook(struct avr_irq_t *irq, uint32_t value, void *param)
{
    imu_bus *bus = param;
    avr_twi_msg_irq_t v;
    double now = (double)bus->avr->cycle / bus->avr->frequency;
    int i;
    (void)irq;
    v.u.v = value;
    if (v.u.twi.msg & TWI_COND_STOP)
        for (i = 0; i < 3; i++)
            bus->chips[i].selected = 0;
    if (v.u.twi.msg & TWI_COND_START) {
        for (i = 0; i < 3; i++) {
            imu_chip *c = &bus->chips[i];
            c->selected = !c->absent && (v.u.twi.addr >> 1) == c->addr;
            if (c->selected) {
                c->got_ptr = 0;
                if (v.u.twi.addr & 1) /* read: a burst sees one conversion */
                    c->latch(c, bus->tr, now);
                avr_raise_irq(bus->irq + TWI_IRQ_INPUT,
                              avr_twi_irq_msg(TWI_COND_ACK, v.u.twi.addr, 1));
            }
        }
    }
    for (i = 0; i < 3; i++) {
        imu_chip *c = &bus->chips[i];
        if (!c->selected)
            continue;
        if (v.u.twi.msg & TWI_COND_WRITE) {
            avr_raise_irq(bus->irq + TWI_IRQ_INPUT, avr_twi_irq_msg(TWI_COND_ACK, c->addr << 1, 1));
            if (!c->got_ptr) {
                c->ptr = v.u.twi.data & 63;
                c->got_ptr = 1;
            } else {
                /* identity and data registers are read-only */
                if (!(c->addr == 0x1E && c->ptr >= 3) && !(c->addr != 0x1E && c->ptr == 0))
                    c->regs[c->ptr] = v.u.twi.data;
                c->writes++;
                c->ptr = c->next_ptr(c, c->ptr);
            }
        }
        if (v.u.twi.msg & TWI_COND_READ) {
            uint8_t d = c->regs[c->ptr];
            c->reads++;
            c->ptr = c->next_ptr(c, c->ptr);
            avr_raise_irq(bus->irq + TWI_IRQ_INPUT,
                          avr_twi_irq_msg(TWI_COND_READ, (uint8_t)((c->addr << 1) | 1), d));
        }
    }
}

static const char *irq_names[2] = {"8>imu.out", "32<imu.in"};

void imu_bus_init(imu_bus *bus, avr_t *avr, traj_t *tr)
{
    imu_chip *c;
    memset(bus, 0, sizeof(*bus));
    bus->avr = avr;
    bus->tr = tr;
    c = &bus->chips[0];
    c->name = "ADXL345";
    c->addr = 0x53;
    c->regs[0x00] = 0xE5;
    c->regs[0x2C] = 0x0A;
    c->latch = adxl_latch;
    c->next_ptr = ptr_inc;
    c = &bus->chips[1];
    c->name = "ITG-3200";
    c->addr = 0x68;
    c->regs[0x00] = 0x68;
    c->latch = itg_latch;
    c->next_ptr = ptr_inc;
    c = &bus->chips[2];
    c->name = "HMC5883L";
    c->addr = 0x1E;
    c->regs[0] = 0x10;
    c->regs[1] = 0x20;
    c->regs[2] = 0x01;
    c->regs[10] = 'H';
    c->regs[11] = '4';
    c->regs[12] = '3';
    c->latch = hmc_latch;
    c->next_ptr = hmc_next;
    for (int i = 0; i < 3; i++)
        bus->chips[i].t0 = tr ? tr->t[0] : 0.0;
    bus->irq = avr_alloc_irq(&avr->irq_pool, 0, 2, irq_names);
    avr_irq_register_notify(bus->irq + TWI_IRQ_OUTPUT, twi_hook, bus);
    avr_connect_irq(bus->irq + TWI_IRQ_INPUT, avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_INPUT));
    avr_connect_irq(avr_io_getirq(avr, AVR_IOCTL_TWI_GETIRQ(0), TWI_IRQ_OUTPUT),
                    bus->irq + TWI_IRQ_OUTPUT);
}
