// Strapdown on an Arduino Uno + SparkFun SEN-10724 (Carrasco & da Silva's
// set-up): raw streaming for Allan-variance recordings, or an attitude filter
// at a timer-paced rate, all sent in the binary protocol of docs/protocol.md
// at 115200 baud.
//
// Start-up: reset cause from MCUSR -> HELLO -> up to 1 s for the PC's frames
// (CALIB frames are applied, a CONFIG ends the wait; skipped after a
// watchdog reset) -> else the EEPROM copy -> else defaults; CONFIG_ACK and
// CALIB_ACK say what is in use. Streaming: the calibration is applied before
// the filter, gyro offsets are measured in a still window at start-up (and at
// rest for filters without a bias state), STATUS goes out about once a
// second, CALIB and CMD frames are served between samples, the watchdog
// resets a board that stops looping.
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <avr/wdt.h>
#include <util/atomic.h>
#include <strapdown.h>
#include <sd_protocol.h>

#include "modes.h"
#include "sen10724.h"
#include "uart.h"

#define FW_VERSION 2
#define BAUD 115200
#define CONFIG_WAIT_MS 1000
#define STATUS_PERIOD_US 1000000UL
#define STATUS_COST_US 1600 // building + queueing one STATUS frame, with margin
// EEPROM layout: configuration, watchdog reset counter, calibration (the
// record of protocol 3, with the gyro matrix: a new place and magic, so a
// board updated from protocol 2 starts uncalibrated rather than misread)
#define EE_CFG 0
#define EE_CFG_MAGIC 0x5E
#define EE_WDT 192
#define EE_CAL 256
#define EE_CAL_MAGIC 0xCB
// Start-up still window (~0.32 s of samples): gyro range per axis <= 4 deg/s
// (57 counts), acc range per axis <= 0.05 g (13 counts); the mean may be up
// to the ITG-3200's +-40 deg/s zero-rate tolerance (in 1/16 count).
#define STILL_GYR_COUNTS 57
#define STILL_ACC_COUNTS 13
#define START_MAX_STEP16 9200
// Rest refresh (ekf only), four windows long (~1.3 s): gyro range <= 2.6 deg/s
// (38 counts), acc range <= 0.055 g (14 counts): the largest ranges of such
// windows at rest with datasheet-noise chips (docs/firmware.md says on which
// simulation); each refresh moves the offsets by at most 0.3 deg/s and all
// refreshes together by at most 1 deg/s from the start-up (or stored)
// offsets: a slow steady turn must not become an offset.
#define REST_GYR_COUNTS 38
#define REST_ACC_COUNTS 14
#define REST_MAX_STEP16 69
#define REST_MAX_DRIFT16 230

static const fw_mode *mode; // NULL: raw streaming
static fw_filter filt;
#if defined(FW_NO_EKF) && defined(FW_NO_EKF_RW)
// no mode of this image runs TRIAD per sample: the reference is only checked
// (in apply_config, on its stack) and the steps get none
#define FW_REF 0
#else
static sd_triad_ref ref; // the reference triad of the EKF modes
#define FW_REF (&ref)
#endif
static sd_proto_calib cal;  // in use: gyro matrix, acc, mag applied in to_si
static int16_t goff16[3];   // gyro offsets in use, 1/16 count
static uint8_t cal_src, gyr_cal, cfg_src;
static uint16_t cal_hash;
static uint8_t reset_cause, chips;
static uint16_t wdt_resets, late, skipped, i2c_err, rx_bad;
// bus recoveries, if the TWI driver counts them (weak: 0 without it)
extern "C" uint16_t twi_recoveries __attribute__((weak));
static uint16_t seq, still_need;
static uint8_t status_chunk;
static volatile uint16_t ticks;
static sd_proto_parser rx;

// MCUSR is read before anything else runs and cleared, and the watchdog is
// stopped (after a watchdog reset it stays on at its shortest timeout). With
// a bootloader that clears MCUSR itself (the Uno's stock optiboot) the cause
// reads 0: unknown.
static uint8_t mcusr_at_reset __attribute__((section(".noinit")));
extern "C" void read_mcusr(void) __attribute__((naked, used, section(".init3")));
void read_mcusr(void)
{
    mcusr_at_reset = MCUSR;
    MCUSR = 0;
    wdt_disable();
}

ISR(TIMER1_COMPA_vect)
{
    ticks++;
}

// Header, then the payload from parts (no frame buffer on the stack: the
// filter step's stack peak is the image's). On AVR the counts, floats and
// the calibration record are little-endian in memory: their bytes are the
// wire's.
struct part {
    const uint8_t *p;
    uint8_t n;
};

static void send_parts(uint8_t type, uint32_t t_us, const struct part *pt, uint8_t np)
{
    uint8_t h[SD_PROTO_HEADER], len = 0, i;
    for (i = 0; i < np; i++)
        len = (uint8_t)(len + pt[i].n);
    h[0] = SD_PROTO_SYNC0;
    h[1] = SD_PROTO_SYNC1;
    h[2] = type;
    h[3] = len;
    sd_proto_put_u16(h + 4, seq++);
    sd_proto_put_u32(h + 6, t_us);
    uint16_t crc = sd_proto_crc16(0xFFFF, h + 2, SD_PROTO_HEADER - 2);
    uart_write(h, SD_PROTO_HEADER);
    for (i = 0; i < np; i++) {
        crc = sd_proto_crc16(crc, pt[i].p, pt[i].n);
        uart_write(pt[i].p, pt[i].n);
    }
    sd_proto_put_u16(h, crc);
    uart_write(h, 2);
}

static void send_frame(uint8_t type, uint32_t t_us, const uint8_t *pl, uint8_t len)
{
    struct part pt = {pl, len};
    send_parts(type, t_us, &pt, 1);
}

// A record in EEPROM: magic, payload, CRC-16 of the payload.
static bool ee_load(uint16_t at, uint8_t magic, uint8_t *pl, uint8_t n)
{
    uint8_t crc[2];
    if (eeprom_read_byte((const uint8_t *)at) != magic)
        return false;
    eeprom_read_block(pl, (const void *)(at + 1), n);
    eeprom_read_block(crc, (const void *)(at + 1 + n), 2);
    return sd_proto_crc16(0xFFFF, pl, n) == sd_proto_get_u16(crc);
}

// The calibration is written to EEPROM byte by byte while the loop waits for
// its tick (3.4 ms per byte on the chip: a blocking write of the record would
// stop the loop for ~0.4 s and overrun the UART's receive buffer). Order:
// magic erased, record, CRC (= its hash), magic; a reset half-way leaves no
// valid record. On AVR the record's bytes are the struct's (little-endian
// IEEE floats, no padding).
static uint8_t ee_cal_pos = 0xFF; // next byte to write, 0xFF: idle

static void ee_cal_pump()
{
    if (ee_cal_pos == 0xFF || !eeprom_is_ready())
        return;
    uint8_t b, p = ee_cal_pos;
    if (p == 0 || p > SD_CAL_BYTES + 2)
        b = p ? EE_CAL_MAGIC : 0xFF;
    else if (p <= SD_CAL_BYTES)
        b = ((const uint8_t *)&cal)[p - 1];
    else
        b = (uint8_t)(p == SD_CAL_BYTES + 1 ? cal_hash & 0xFF : cal_hash >> 8);
    eeprom_update_byte((uint8_t *)(EE_CAL + (p > SD_CAL_BYTES + 2 ? 0 : p)), b); // magic last, at 0
    ee_cal_pos = p > SD_CAL_BYTES + 2 ? 0xFF : (uint8_t)(p + 1);
}

static void ee_store(uint16_t at, uint8_t magic, const uint8_t *pl, uint8_t n)
{
    uint8_t crc[2];
    sd_proto_put_u16(crc, sd_proto_crc16(0xFFFF, pl, n));
    eeprom_update_byte((uint8_t *)at, 0xFF); // invalid while half written
    eeprom_update_block(pl, (void *)(at + 1), n);
    eeprom_update_block(crc, (void *)(at + 1 + n), 2);
    eeprom_update_byte((uint8_t *)at, magic);
}

// rad/s -> 1/16 count, rounded, clamped to the int16 range
static int16_t to16(float rad_s)
{
    float c = rad_s * (16.0f / SEN_GYR_LSB);
    c = c > 32767.0f ? 32767.0f : c < -32767.0f ? -32767.0f : c;
    return (int16_t)lroundf(c);
}

// cal has just been replaced: its source, hash, and the gyro offsets
static void use_calib(uint8_t src)
{
    cal_src = src;
    cal_hash = sd_proto_calib_hash(&cal);
    // measured offsets are fresher than stored ones
    if (gyr_cal < SD_GYR_CAL_STARTUP) {
        for (uint8_t i = 0; i < 3; i++)
            goff16[i] = to16(cal.gyr_offset[i]);
        gyr_cal = src == SD_CAL_DEFAULT ? SD_GYR_CAL_ZERO : SD_GYR_CAL_STORED;
    }
}

// result, source, hash, then the record in use (the struct's bytes on AVR)
static void send_calib_ack(uint8_t result)
{
    uint8_t pl[4];
    pl[0] = result;
    pl[1] = cal_src;
    sd_proto_put_u16(pl + 2, cal_hash);
    struct part pt[2] = {{pl, 4}, {(const uint8_t *)&cal, SD_CAL_BYTES}};
    send_parts(SD_PT_CALIB_ACK, micros(), pt, 2);
}

// A CALIB frame is applied whole or not at all; the ACK says which.
static void on_calib(const uint8_t *pl)
{
    uint8_t r = (uint8_t)sd_proto_calib_unpack(&cal, pl + 2, SD_CAL_BYTES);
    if (r == SD_RES_OK) {
        use_calib(SD_CAL_HOST);
        // (re)start the write; one without save cancels a pending one (the
        // EEPROM then holds no valid record: the next boot uses the defaults)
        ee_cal_pos = (pl[0] & 1) ? 0 : 0xFF;
    } else {
        rx_bad++;
    }
    send_calib_ack(r);
}

// Frames from the PC between samples (CONFIG only counts at start-up).
static void serve_rx()
{
    while (uart_available()) {
        if (!sd_proto_feed(&rx, (uint8_t)uart_read()))
            continue;
        if (rx.type == SD_PT_CALIB) {
            on_calib(rx.payload);
        } else if (rx.type == SD_PT_CMD && rx.payload[0] == SD_CMD_CALIB) {
            send_calib_ack(SD_RES_OK);
        } else if (rx.type == SD_PT_CMD && rx.payload[0] == SD_CMD_WDT_TEST) {
            uart_flush();
            for (;;) // no wdt_reset: the watchdog must restart the board
                ;
        } else {
            rx_bad++;
        }
    }
}

// Waits for a CONFIG frame, serving CALIB frames meanwhile; a refused
// CONFIG (*result says why) keeps the board waiting for a better one.
static uint8_t receive_config(sd_proto_config *c, uint8_t *result)
{
    uint8_t pl[SD_PL_CONFIG];
    unsigned long t0 = millis();
    *result = SD_RES_NONE;
    while (millis() - t0 < CONFIG_WAIT_MS && !(reset_cause & SD_RST_WATCHDOG)) {
        wdt_reset();
        while (uart_available()) {
            if (!sd_proto_feed(&rx, (uint8_t)uart_read()))
                continue;
            if (rx.type == SD_PT_CALIB) {
                on_calib(rx.payload);
            } else if (rx.type != SD_PT_CONFIG) {
                rx_bad++;
            } else if (sd_proto_config_unpack(c, rx.payload, rx.len) != 0) {
                *result = SD_RES_BAD;
                rx_bad++;
            } else if (!sd_proto_rate_ok(c->rate_hz, F_CPU)) {
                *result = SD_RES_RATE;
                rx_bad++;
            } else {
                if (c->save & 1)
                    ee_store(EE_CFG, EE_CFG_MAGIC, rx.payload, SD_PL_CONFIG);
                *result = SD_RES_OK;
                return SD_CFG_FRAME;
            }
        }
        ee_cal_pump();
    }
    if (ee_load(EE_CFG, EE_CFG_MAGIC, pl, SD_PL_CONFIG) && sd_proto_config_unpack(c, pl, SD_PL_CONFIG) == 0 &&
        sd_proto_rate_ok(c->rate_hz, F_CPU))
        return SD_CFG_EEPROM;
    sd_proto_config_defaults(c);
    return SD_CFG_DEFAULT;
}

static void apply_config(sd_proto_config *c, uint8_t *result)
{
    sd_real acc_ref[3], mag_ref[3];
#if defined(FW_NO_EKF) && defined(FW_NO_EKF_RW)
    sd_triad_ref ref;
#endif
    sd_frame_acc_ref(c->frame ? SD_FRAME_ENU : SD_FRAME_NED, acc_ref);
    for (uint8_t i = 0; i < 3; i++)
        mag_ref[i] = c->mag_ref[i];
    mode = fw_mode_find(c->mode);
    if (!mode && cfg_src == SD_CFG_DEFAULT && fw_mode_count) {
        mode = &fw_modes[0]; // the image's default mode (modes.c)
        c->mode = mode->id;
    }
    if (!mode && c->mode != SD_MODE_RAW && *result == SD_RES_OK)
        *result = SD_RES_MODE;
    // an unusable reference field falls back to raw streaming (ACK says so)
    if (mode && sd_triad_ref_init(&ref, acc_ref, mag_ref, (sd_triad_method)c->triad_method) != SD_OK)
        mode = 0;
    if (!mode)
        c->mode = SD_MODE_RAW;
    else
        mode->init(&filt, c);
}

static uint8_t timer_shift; // timer counts -> us: 0.5 us (prescaler 8) or 4 us (64)

static void timer1_start(uint16_t rate_hz)
{
    // CTC on OCR1A; prescaler 8 (0.5 us) down to 31 Hz, else 64 (4 us); the
    // rate was checked by sd_proto_rate_ok (same choice, rounded top)
    uint32_t f = F_CPU / 8;
    uint8_t cs = _BV(CS11);
    timer_shift = 0;
    if ((f + rate_hz / 2) / rate_hz > 65536UL) {
        f = F_CPU / 64;
        cs = _BV(CS11) | _BV(CS10);
        timer_shift = 3;
    }
    uint32_t top = (f + rate_hz / 2) / rate_hz;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        TCCR1A = 0;
        TCCR1B = _BV(WGM12) | cs;
        OCR1A = (uint16_t)(top - 1);
        TCNT1 = 0;
        TIFR1 = _BV(OCF1A);
        TIMSK1 = _BV(OCIE1A);
        ticks = 0;
    }
}

void setup()
{
    sd_proto_config c;
    uint8_t pl[SD_PL_CONFIG_ACK], result;
    reset_cause = mcusr_at_reset & 0x0F;
    wdt_enable(WDTO_500MS);
    uart_begin(BAUD);
    sd_proto_parser_init(&rx);
    wdt_resets = eeprom_read_word((const uint16_t *)EE_WDT);
    if (wdt_resets == 0xFFFF) // erased EEPROM
        wdt_resets = 0;
    if (reset_cause & SD_RST_WATCHDOG)
        eeprom_update_word((uint16_t *)EE_WDT, ++wdt_resets);
    sd_proto_config_defaults(&c);
    chips = sen10724_begin(c.rate_hz);

    {
        uint8_t b[SD_CAL_BYTES];
        if (ee_load(EE_CAL, EE_CAL_MAGIC, b, SD_CAL_BYTES) &&
            sd_proto_calib_unpack(&cal, b, SD_CAL_BYTES) == SD_RES_OK) {
            use_calib(SD_CAL_EEPROM);
        } else {
            sd_proto_calib_defaults(&cal);
            use_calib(SD_CAL_DEFAULT);
        }
    }

    sd_proto_hello h;
    h.proto = SD_PROTO_VERSION;
    h.fw = FW_VERSION;
    h.chips = chips;
    h.modes = fw_mode_mask();
    h.f_cpu = F_CPU;
    h.acc_lsb = SEN_ACC_LSB;
    h.gyr_lsb = SEN_GYR_LSB;
    h.mag_lsb = SEN_MAG_LSB;
    h.reset = reset_cause;
    h.fw_flags = 0;
    h.wdt_resets = wdt_resets;
    sd_proto_hello_pack(&h, pl);
    send_frame(SD_PT_HELLO, micros(), pl, SD_PL_HELLO);

    cfg_src = receive_config(&c, &result);
    apply_config(&c, &result);
    pl[0] = cfg_src;
    pl[1] = result;
    sd_proto_config_pack(&c, pl + 2);
    send_frame(SD_PT_CONFIG_ACK, micros(), pl, SD_PL_CONFIG_ACK);
    send_calib_ack(SD_RES_OK);
    uart_flush();

    chips = sen10724_begin(c.rate_hz); // output data rates for this rate
    still_need = c.rate_hz * 8 / 25;   // 0.32 s of samples
    if (still_need < 8)
        still_need = 8;
    set_sleep_mode(SLEEP_MODE_IDLE);
    timer1_start(c.rate_hz);
}

static void send_status()
{
    sd_proto_status s;
    uint8_t pl[SD_PL_STATUS];
    s.cfg_src = cfg_src;
    s.cal_src = cal_src;
    s.cal_hash = cal_hash;
    s.gyr_cal = gyr_cal;
    s.reset = reset_cause;
    s.wdt_resets = wdt_resets;
    s.late = late;
    s.skipped = skipped;
    s.rx_crc = rx.crc_errors;
    s.rx_bad = (uint16_t)(rx_bad + rx.bad_headers);
    s.i2c_err = i2c_err;
    s.bus_recoveries = &twi_recoveries ? twi_recoveries : 0;
    s.chunk = status_chunk;
    memcpy(s.data, (const uint8_t *)&cal + SD_CAL_CHUNK * status_chunk, SD_CAL_CHUNK);
    if (++status_chunk == SD_CAL_CHUNKS)
        status_chunk = 0;
    sd_proto_status_pack(&s, pl);
    send_frame(SD_PT_STATUS, micros(), pl, SD_PL_STATUS);
}

// Sleeps until the next timer tick, sending a due STATUS while the UART has
// room for it (never blocking; after 2 s overdue it is sent anyway). Counts
// the ticks skipped and the samples started later than SD_LATE_US.
// not inlined into loop(): its frame (and send_status's) stays off the step's stack
__attribute__((noinline)) static void wait_tick()
{
    static uint16_t last;
    static uint32_t status_at;
    uint16_t now, since;
    for (;;) {
        wdt_reset();
        cli();
        now = ticks;
        since = TCNT1;
        if (now != last)
            break;
        uint16_t left = (uint16_t)(OCR1A - since);
        sei();
        // building and queueing a STATUS takes ~1.1 ms: only with time to spare
        // before the next tick and room in the UART buffer (or 2 s overdue)
        uint32_t t = micros();
        if ((int32_t)(t - status_at) >= 0 &&
            ((((uint32_t)left << timer_shift) / 2 > STATUS_COST_US &&
              uart_tx_room() >= SD_PL_STATUS + SD_PROTO_OVERHEAD) ||
             (int32_t)(t - status_at) > 2 * (int32_t)STATUS_PERIOD_US)) {
            send_status();
            status_at = t + STATUS_PERIOD_US;
            continue;
        }
        ee_cal_pump();
        serve_rx();
        cli();
        if (ticks == last) { // sei + sleep: no interrupt slips in between
            sleep_enable();
            sei();
            sleep_cpu();
            sleep_disable();
        }
        sei();
    }
    sei();
    uint16_t skip = (uint16_t)(now - last - 1);
    skipped += skip;
    late += skip;
    if (((uint32_t)since << timer_shift) / 2 > SD_LATE_US)
        late++;
    last = now;
}

// the calibration state every frame carries: cal u8, hash u16, gyro offsets
static void put_cal(uint8_t *p)
{
    p[0] = (uint8_t)(cal_src | (gyr_cal << 2));
    sd_proto_put_u16(p + 1, cal_hash);
    for (uint8_t i = 0; i < 3; i++)
        sd_proto_put_u16(p + 3 + 2 * i, (uint16_t)goff16[i]);
}

// counts -> SI in the order acc, gyr, mag (NaN for a failed read), calibrated:
// gyr = G (g - offset), acc = A (a - offset), mag = M (m - offset); the gyro
// offsets are goff16 (measured or stored, raw domain), subtracted in counts
static const uint8_t sen_err[3] = {SD_ST_ACC_ERR, SD_ST_GYR_ERR, SD_ST_MAG_ERR | SD_ST_MAG_OVF};

static void apply3(const float *M, const float *off, sd_real *v)
{
    sd_real m[3];
    for (uint8_t i = 0; i < 3; i++)
        m[i] = off ? v[i] - off[i] : v[i];
    for (uint8_t i = 0; i < 3; i++)
        v[i] = M[3 * i] * m[0] + M[3 * i + 1] * m[1] + M[3 * i + 2] * m[2];
}

static void to_si(const struct sen10724_raw *r, uint8_t st, sd_real v[9])
{
    for (uint8_t i = 0; i < 3; i++) {
        v[SEN_ACC + i] = r->c[SEN_ACC + i] * SEN_ACC_LSB;
        v[SEN_GYR + i] = ((int32_t)r->c[SEN_GYR + i] * 16 - goff16[i]) * (SEN_GYR_LSB / 16.0f);
        v[SEN_MAG + i] = r->c[SEN_MAG + i] * SEN_MAG_LSB;
    }
    apply3(cal.gyr_matrix, 0, v + SEN_GYR);
    apply3(cal.acc_matrix, cal.acc_offset, v + SEN_ACC);
    apply3(cal.mag_matrix, cal.mag_offset, v + SEN_MAG);
    for (uint8_t i = 0; i < 9; i++)
        if (st & sen_err[i / 3])
            v[i] = (sd_real)NAN;
}

// Still-window gyro offsets. At start-up, while the board has not moved since
// power-on, each still window refines the offsets to the mean of all still
// samples so far (a first estimate after one window, ~0.32 s), for four
// windows: as long as a rest refresh's window, so the start-up offsets are as
// good as a refresh's. Later, four-window refreshes at rest, only for filters
// without a gyro bias state (ekf), within tight bounds (they follow a drift).
static int16_t absd(int16_t a, int16_t b)
{
    int16_t d = (int16_t)(a - b);
    return d < 0 ? (int16_t)-d : d;
}

static void still_window(const struct sen10724_raw *r, uint8_t st)
{
    static int32_t sum[3], tot[3];
    static int16_t lo[6], hi[6], ref16[3];
    static uint16_t n, tot_n;
    static bool first_done, moved;
#ifdef FW_NO_EKF
    // every mode of this image estimates the gyro bias: no refresh at rest
    if (moved)
        return;
#endif
    if (st & (SD_ST_ACC_ERR | SD_ST_GYR_ERR)) {
        n = 0;
        return;
    }
    for (uint8_t i = 0; i < 6; i++) {
        int16_t c = r->c[i]; // acc 0..2, gyr 3..5
        if (n == 0 || c < lo[i])
            lo[i] = c;
        if (n == 0 || c > hi[i])
            hi[i] = c;
        if (i >= 3)
            sum[i - 3] = (n == 0 ? 0 : sum[i - 3]) + c;
    }
    bool startup = !moved;
    uint16_t need = startup ? still_need : (uint16_t)(4 * still_need);
    if (++n < need)
        return;
    n = 0;
    bool still = true;
    for (uint8_t i = 0; i < 6; i++) {
        int16_t lim = startup ? (i < 3 ? STILL_ACC_COUNTS : STILL_GYR_COUNTS)
                              : (i < 3 ? REST_ACC_COUNTS : REST_GYR_COUNTS);
        if (hi[i] - lo[i] > lim)
            still = false;
    }
    if (!first_done) {
        first_done = true;
        for (uint8_t i = 0; i < 3; i++)
            ref16[i] = goff16[i]; // stored (or zero) unless measured now
    }
    if (startup && (!still || tot_n >= 4 * still_need))
        moved = true; // the start-up measurement is over
    if (!still || (!startup && (!mode || mode->has_bias)) || (startup && moved))
        return;
    int16_t m16[3];
    if (startup)
        tot_n += need;
    for (uint8_t i = 0; i < 3; i++) {
        if (startup)
            tot[i] += sum[i];
        m16[i] = startup ? (int16_t)(tot[i] * 16 / (int32_t)tot_n)
                         : (int16_t)(sum[i] * 16 / (int32_t)need);
        if (startup ? absd(m16[i], goff16[i]) > START_MAX_STEP16
                    : absd(m16[i], goff16[i]) > REST_MAX_STEP16 ||
                          absd(m16[i], ref16[i]) > REST_MAX_DRIFT16) {
            moved = true;
            return;
        }
    }
    for (uint8_t i = 0; i < 3; i++) {
        goff16[i] = m16[i];
        if (startup)
            ref16[i] = m16[i];
    }
    gyr_cal = startup ? SD_GYR_CAL_STARTUP : SD_GYR_CAL_REST;
}

static void put_counts(uint8_t *p, const struct sen10724_raw *r)
{
    for (uint8_t i = 0; i < 9; i++)
        sd_proto_put_u16(p + 2 * i, (uint16_t)r->c[i]);
}

void loop()
{
    static struct sen10724_raw r;
    static uint32_t t_prev;
    static bool have_prev;

    wait_tick();
    uint32_t t_us = micros();
    uint8_t st = sen10724_read(&r);
    if (st & (SD_ST_ACC_ERR | SD_ST_GYR_ERR | SD_ST_MAG_ERR))
        i2c_err++; // the driver recovers the bus itself after a failed transfer

    if (!mode) {
        uint8_t pl[SD_PL_RAW];
        pl[0] = st;
        sd_proto_put_u16(pl + 1, late);
        put_counts(pl + 3, &r);
        put_cal(pl + 21);
        send_frame(SD_PT_RAW, t_us, pl, SD_PL_RAW);
    } else {
        // the samples, then (once the step has used them) the frame's payload, in
        // one stack slot: the step's stack peak is the image's
        union {
            sd_real v[9];
            uint8_t pl[SD_PL_EST];
        } u;
        sd_real *v = u.v, q[4];
        uint8_t *pl = u.pl;
        to_si(&r, st, v);
        sd_real dt = have_prev ? (sd_real)(t_us - t_prev) * SD_C(1e-6) : SD_C(0.0);
        t_prev = t_us;
        have_prev = true;

        uint32_t c0 = micros();
        int fl = mode->step(&filt, FW_REF, v + SEN_GYR, v + SEN_ACC, v + SEN_MAG, dt, q);
        uint32_t busy = micros() - c0;

        pl[0] = st;
        pl[1] = (uint8_t)fl;
        pl[2] = (uint8_t)mode->id;
        sd_proto_put_u16(pl + 3, late);
        sd_proto_put_u16(pl + 5, busy > 65535UL ? 65535U : (uint16_t)busy);
        put_counts(pl + 7, &r);
        for (uint8_t i = 0; i < 4; i++)
            sd_proto_put_f32(pl + 25 + 4 * i, (float)q[i]);
        put_cal(pl + 41);
        send_frame(SD_PT_EST, t_us, pl, SD_PL_EST);
    }
    // after the frame (so the one sent carries the offsets it was computed with)
    still_window(&r, st);
    serve_rx();
}
