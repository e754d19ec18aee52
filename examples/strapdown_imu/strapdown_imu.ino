// Strapdown on an Arduino Uno + SparkFun SEN-10724 (Carrasco & da Silva's
// set-up): raw streaming for Allan-variance recordings, or TRIAD + EKF
// (standard or gyro random-walk augmented) at a timer-paced rate, all sent
// in the binary protocol of docs/protocol.md at 115200 baud.
//
// Start-up: HELLO -> wait 1 s for a CONFIG frame from the PC (reference
// field, magnetometer calibration, mode, rate) -> else the one stored in
// EEPROM -> else defaults; CONFIG_ACK echoes what is in use.
#include <Arduino.h>
#include <avr/eeprom.h>
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <util/atomic.h>
#include <strapdown.h>
#include <sd_protocol.h>

#include "modes.h"
#include "sen10724.h"

#define FW_VERSION 1
#define BAUD 115200
#define CONFIG_WAIT_MS 1000
#define EE_MAGIC 0x5D

static const fw_mode *mode; // NULL: raw streaming
static fw_filter filt;
static sd_triad_ref ref;
static float mag_off[3], mag_S[9];
static uint8_t chips;
static uint16_t seq;
static uint16_t missed;
static volatile uint16_t ticks;

ISR(TIMER1_COMPA_vect)
{
    ticks++;
}

static void send_frame(uint8_t type, uint32_t t_us, const uint8_t *pl, uint8_t len)
{
    uint8_t buf[SD_PROTO_OVERHEAD + SD_PL_CONFIG_ACK];
    size_t n = sd_proto_encode(buf, type, seq++, t_us, pl, len);
    Serial.write(buf, n);
}

static bool eeprom_load(sd_proto_config *c)
{
    uint8_t b[1 + SD_PL_CONFIG + 2];
    eeprom_read_block(b, (const void *)0, sizeof(b));
    if (b[0] != EE_MAGIC ||
        sd_proto_crc16(0xFFFF, b + 1, SD_PL_CONFIG) != sd_proto_get_u16(b + 1 + SD_PL_CONFIG))
        return false;
    return sd_proto_config_unpack(c, b + 1, SD_PL_CONFIG) == 0;
}

static void eeprom_store(const uint8_t *pl)
{
    uint8_t b[1 + SD_PL_CONFIG + 2];
    b[0] = EE_MAGIC;
    memcpy(b + 1, pl, SD_PL_CONFIG);
    sd_proto_put_u16(b + 1 + SD_PL_CONFIG, sd_proto_crc16(0xFFFF, pl, SD_PL_CONFIG));
    eeprom_update_block(b, (void *)0, sizeof(b));
}

// Waits for a CONFIG frame; the parser lives on the stack (start-up only).
static uint8_t receive_config(sd_proto_config *c)
{
    sd_proto_parser p;
    sd_proto_parser_init(&p);
    unsigned long t0 = millis();
    while (millis() - t0 < CONFIG_WAIT_MS) {
        while (Serial.available()) {
            if (sd_proto_feed(&p, (uint8_t)Serial.read()) && p.type == SD_PT_CONFIG &&
                sd_proto_config_unpack(c, p.payload, p.len) == 0) {
                if (c->save & 1)
                    eeprom_store(p.payload);
                return SD_CFG_FRAME;
            }
        }
    }
    if (eeprom_load(c))
        return SD_CFG_EEPROM;
    sd_proto_config_defaults(c);
    return SD_CFG_DEFAULT;
}

static void apply_config(sd_proto_config *c)
{
    sd_real acc_ref[3], mag_ref[3];
    sd_frame_acc_ref(c->frame ? SD_FRAME_ENU : SD_FRAME_NED, acc_ref);
    for (uint8_t i = 0; i < 3; i++) {
        mag_ref[i] = c->mag_ref[i];
        mag_off[i] = c->mag_offset[i];
    }
    for (uint8_t i = 0; i < 9; i++)
        mag_S[i] = c->mag_soft[i];
    mode = fw_mode_find(c->mode);
    // an unusable reference field falls back to raw streaming (ACK says so)
    if (mode && sd_triad_ref_init(&ref, acc_ref, mag_ref, (sd_triad_method)c->triad_method) != SD_OK)
        mode = 0;
    if (!mode)
        c->mode = SD_MODE_RAW;
    else
        mode->init(&filt, c);
}

static void timer1_start(uint16_t rate_hz)
{
    // CTC on OCR1A; prescaler 8 (0.5 us ticks) down to 31 Hz, else 64
    uint32_t top = F_CPU / 8 / rate_hz;
    uint8_t cs = _BV(CS11);
    if (top > 65536UL) {
        top = F_CPU / 64 / rate_hz;
        cs = _BV(CS11) | _BV(CS10);
    }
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
    uint8_t pl[SD_PL_CONFIG_ACK];
    Serial.begin(BAUD);
    sd_proto_config_defaults(&c);
    chips = sen10724_begin(c.rate_hz);

    sd_proto_hello h;
    h.proto = SD_PROTO_VERSION;
    h.fw = FW_VERSION;
    h.chips = chips;
    h.modes = fw_mode_mask();
    h.f_cpu = F_CPU;
    h.acc_lsb = SEN_ACC_LSB;
    h.gyr_lsb = SEN_GYR_LSB;
    h.mag_lsb = SEN_MAG_LSB;
    sd_proto_hello_pack(&h, pl);
    send_frame(SD_PT_HELLO, micros(), pl, SD_PL_HELLO);

    pl[0] = receive_config(&c);
    apply_config(&c);
    sd_proto_config_pack(&c, pl + 1);
    send_frame(SD_PT_CONFIG_ACK, micros(), pl, SD_PL_CONFIG_ACK);
    Serial.flush();

    chips = sen10724_begin(c.rate_hz); // output data rates for this rate
    set_sleep_mode(SLEEP_MODE_IDLE);
    timer1_start(c.rate_hz);
}

// Sleeps until the next timer tick; counts the ticks that passed unserved.
static void wait_tick()
{
    static uint16_t last;
    uint16_t now;
    for (;;) {
        cli();
        now = ticks;
        if (now != last)
            break;
        sleep_enable();
        sei();
        sleep_cpu();
        sleep_disable();
    }
    sei();
    missed += (uint16_t)(now - last - 1);
    last = now;
}

static void put_counts(uint8_t *p, const struct sen10724_raw *r)
{
    for (uint8_t i = 0; i < 9; i++)
        sd_proto_put_u16(p + 2 * i, (uint16_t)r->c[i]);
}

// counts -> SI in the order acc, gyr, mag (NaN for a failed read); the
// magnetometer calibrated: m = S (m_raw - offset)
static const float sen_lsb[3] = {SEN_ACC_LSB, SEN_GYR_LSB, SEN_MAG_LSB};
static const uint8_t sen_err[3] = {SD_ST_ACC_ERR, SD_ST_GYR_ERR, SD_ST_MAG_ERR | SD_ST_MAG_OVF};

static void to_si(const struct sen10724_raw *r, uint8_t st, sd_real v[9])
{
    sd_real m[3];
    for (uint8_t i = 0; i < 9; i++) {
        uint8_t s = i / 3;
        v[i] = (st & sen_err[s]) ? (sd_real)NAN : r->c[i] * sen_lsb[s];
    }
    for (uint8_t i = 0; i < 3; i++)
        m[i] = v[SEN_MAG + i] - mag_off[i];
    for (uint8_t i = 0; i < 3; i++)
        v[SEN_MAG + i] = mag_S[3 * i] * m[0] + mag_S[3 * i + 1] * m[1] + mag_S[3 * i + 2] * m[2];
}

void loop()
{
    static struct sen10724_raw r;
    static uint32_t t_prev;
    static bool have_prev;
    uint8_t pl[SD_PL_EST];

    wait_tick();
    uint32_t t_us = micros();
    uint8_t st = sen10724_read(&r);

    if (!mode) {
        pl[0] = st;
        sd_proto_put_u16(pl + 1, missed);
        put_counts(pl + 3, &r);
        send_frame(SD_PT_RAW, t_us, pl, SD_PL_RAW);
        return;
    }

    sd_real v[9], q[4];
    to_si(&r, st, v);
    sd_real dt = have_prev ? (sd_real)(t_us - t_prev) * SD_C(1e-6) : SD_C(0.0);
    t_prev = t_us;
    have_prev = true;

    uint32_t c0 = micros();
    int fl = mode->step(&filt, &ref, v + SEN_GYR, v + SEN_ACC, v + SEN_MAG, dt, q);
    uint32_t busy = micros() - c0;

    pl[0] = st;
    pl[1] = (uint8_t)fl;
    pl[2] = (uint8_t)mode->id;
    sd_proto_put_u16(pl + 3, missed);
    sd_proto_put_u16(pl + 5, busy > 65535UL ? 65535U : (uint16_t)busy);
    put_counts(pl + 7, &r);
    for (uint8_t i = 0; i < 4; i++)
        sd_proto_put_f32(pl + 25 + 4 * i, (float)q[i]);
    send_frame(SD_PT_EST, t_us, pl, SD_PL_EST);
}
