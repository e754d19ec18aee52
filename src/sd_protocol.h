/* Binary serial protocol between the board and the PC (docs/protocol.md).
 * Frame: A5 5A | type u8 | len u8 | seq u16 | t_us u32 | payload[len] | crc u16
 * little-endian; CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over
 * type..payload. Portable C99: used by the firmware, the simavr harness and
 * the C tests; the PC decoder (python/strapdown/io/serial_protocol.py)
 * follows the same layout. Wire floats are IEEE-754 binary32 in every build. */
#ifndef SD_PROTOCOL_H
#define SD_PROTOCOL_H

#include <stddef.h>
#include <stdint.h>

#include "sd_status.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SD_PROTO_VERSION 3
#define SD_PROTO_SYNC0 0xA5
#define SD_PROTO_SYNC1 0x5A
#define SD_PROTO_HEADER 10 /* sync, type, len, seq, t_us */
#define SD_PROTO_OVERHEAD 12
#define SD_PROTO_MAX_PAYLOAD 148 /* CALIB_ACK */
#define SD_PROTO_MAX_FRAME (SD_PROTO_MAX_PAYLOAD + SD_PROTO_OVERHEAD)

/* frame types; the payload length of each is fixed */
enum sd_proto_type {
    SD_PT_HELLO = 0x01,      /* board -> PC at start-up, with the reset cause */
    SD_PT_CONFIG = 0x02,     /* PC -> board: configuration (start-up window only) */
    SD_PT_CONFIG_ACK = 0x03, /* board -> PC: source, result + the configuration in use */
    SD_PT_CALIB = 0x04,      /* PC -> board: sensor calibration (any time) */
    SD_PT_CALIB_ACK = 0x05,  /* board -> PC: result, source, hash + the calibration in use */
    SD_PT_CMD = 0x06,        /* PC -> board: a command (SD_CMD_*) */
    SD_PT_RAW = 0x10,        /* board -> PC: one sample of raw counts */
    SD_PT_EST = 0x11,        /* board -> PC: raw counts + on-board quaternion */
    SD_PT_STATUS = 0x12      /* board -> PC: about once a second, counters + calibration */
};

#define SD_PL_HELLO 24
#define SD_PL_CONFIG 54
#define SD_PL_CONFIG_ACK (2 + SD_PL_CONFIG)
#define SD_CAL_FLOATS 36
#define SD_CAL_BYTES (4 * SD_CAL_FLOATS) /* the calibration record, hashed */
#define SD_PL_CALIB (2 + SD_CAL_BYTES)
#define SD_PL_CALIB_ACK (4 + SD_CAL_BYTES)
#define SD_PL_CMD 2
#define SD_PL_RAW 30
#define SD_PL_EST 50
#define SD_CAL_CHUNKS 6                             /* STATUS frames that carry the whole record */
#define SD_CAL_CHUNK (SD_CAL_BYTES / SD_CAL_CHUNKS) /* 24 bytes of it per STATUS frame */
#define SD_PL_STATUS (21 + SD_CAL_CHUNK)

/* estimation modes (protocol ids; the firmware's mode table maps them) */
enum sd_proto_mode { SD_MODE_RAW = 0, SD_MODE_EKF = 1, SD_MODE_EKF_RW = 2, SD_MODE_MEKF = 3 };

/* where the board's configuration came from (CONFIG_ACK, STATUS) */
enum sd_proto_cfg_src { SD_CFG_DEFAULT = 0, SD_CFG_FRAME = 1, SD_CFG_EEPROM = 2 };
/* where the calibration came from (CALIB_ACK, STATUS, every RAW/EST frame) */
enum sd_proto_cal_src { SD_CAL_DEFAULT = 0, SD_CAL_EEPROM = 1, SD_CAL_HOST = 2 };
/* the gyro offsets the board subtracts (bits 2-3 of the frames' cal byte) */
enum sd_proto_gyr_cal {
    SD_GYR_CAL_ZERO = 0,    /* none: the defaults' zero offsets */
    SD_GYR_CAL_STORED = 1,  /* those of the calibration record (not still at start-up) */
    SD_GYR_CAL_STARTUP = 2, /* measured in the still window at start-up */
    SD_GYR_CAL_REST = 3     /* refreshed later, at rest */
};
/* result codes of CONFIG_ACK / CALIB_ACK */
enum sd_proto_result {
    SD_RES_OK = 0,
    SD_RES_NONE = 1,     /* CONFIG_ACK: no CONFIG frame arrived */
    SD_RES_BAD = 2,      /* a field out of range or not finite */
    SD_RES_RATE = 3,     /* the timer cannot make this rate */
    SD_RES_SINGULAR = 4, /* CALIB: a matrix that cannot be a calibration */
    SD_RES_MODE = 5      /* CONFIG: mode not in this image (raw used) */
};
/* commands (CMD payload: cmd u8, arg u8) */
enum sd_proto_cmd {
    SD_CMD_CALIB = 1,   /* send CALIB_ACK with the calibration in use */
    SD_CMD_WDT_TEST = 2 /* stop feeding the watchdog: the board must reset (self-test) */
};
/* reset cause bits (HELLO, STATUS): the ATmega328P's MCUSR */
#define SD_RST_POWER 0x01
#define SD_RST_EXTERNAL 0x02
#define SD_RST_BROWNOUT 0x04
#define SD_RST_WATCHDOG 0x08

/* status bits of RAW/EST frames (sensor side) */
#define SD_ST_ACC_ERR 0x01 /* I2C read failed, counts are stale */
#define SD_ST_GYR_ERR 0x02
#define SD_ST_MAG_ERR 0x04
#define SD_ST_MAG_OVF 0x08       /* HMC5883L reported overflow (-4096) */
#define SD_ST_BUS_RECOVERED 0x10 /* the bus was recovered before this sample */

/* Lateness margin: a sample whose processing starts more than this after
 * its timer tick counts as missed (as does a tick skipped entirely). */
#define SD_LATE_US 200

/* Sensor calibration, applied by the board before the filters:
 *   gyr = G (g_raw - gyr_offset)
 *   acc = A (a_raw - acc_offset)
 *   mag = M (m_raw - mag_offset)
 * SI units (rad/s, m/s^2, uT); G, A, M row-major 3x3 (M may carry a mounting
 * rotation: it need not be symmetric). The board's measured gyro offsets
 * replace gyr_offset; G applies after them. */
typedef struct {
    float gyr_offset[3];
    float acc_offset[3];
    float acc_matrix[9];
    float mag_offset[3];
    float mag_matrix[9];
    float gyr_matrix[9]; /* last: the older record's layout is its prefix */
} sd_proto_calib;

/* Configuration: mode, rate and reference field reach the board here, not
 * by rebuilding (the sensor calibration has its own frame, CALIB). Filter parameters <= 0 mean "firmware
 * default" (sd_ekf_default_params / sd_ekf_rw_default_params). */
typedef struct {
    uint8_t mode;         /* enum sd_proto_mode */
    uint8_t triad_method; /* sd_triad_method */
    uint16_t rate_hz;     /* sample rate, timer-paced */
    uint8_t save;         /* bit 0: store in EEPROM for later boots */
    uint8_t frame;        /* sd_frame: 0 NED, 1 ENU */
    float mag_ref[3];     /* reference field in the navigation frame, uT */
    float gyr_noise[3];   /* gyro white-noise density, rad/s/sqrt(Hz) */
    float bias_rw[3];     /* gyro bias random walk, rad/s/sqrt(s) */
    float meas_var;       /* TRIAD quaternion variance (R diagonal) */
    float p0;             /* initial quaternion-component variance */
    float p0_bias;        /* initial bias variance, (rad/s)^2 */
} sd_proto_config;

/* HELLO: what the board is and how to scale its counts to SI */
typedef struct {
    uint8_t proto;       /* SD_PROTO_VERSION */
    uint8_t fw;          /* firmware version */
    uint8_t chips;       /* bit 0 ADXL345, 1 ITG-3200, 2 HMC5883L: identity OK */
    uint8_t modes;       /* bit per supported mode id */
    uint32_t f_cpu;      /* Hz */
    float acc_lsb;       /* m/s^2 per count */
    float gyr_lsb;       /* rad/s per count */
    float mag_lsb;       /* uT per count */
    uint8_t reset;       /* SD_RST_* bits: why the board (re)started */
    uint8_t fw_flags;    /* reserved, 0 */
    uint16_t wdt_resets; /* watchdog resets counted in EEPROM since it was erased */
} sd_proto_hello;

/* STATUS: what the PC needs to trust the stream, from any point in it */
typedef struct {
    uint8_t cfg_src;   /* sd_proto_cfg_src */
    uint8_t cal_src;   /* sd_proto_cal_src */
    uint16_t cal_hash; /* sd_proto_calib_hash of the calibration in use */
    uint8_t gyr_cal;   /* sd_proto_gyr_cal */
    uint8_t reset;     /* SD_RST_* of the last start */
    uint16_t wdt_resets;
    uint16_t late;           /* samples started > SD_LATE_US after their tick, or skipped */
    uint16_t skipped;        /* of which ticks skipped entirely */
    uint16_t rx_crc;         /* PC -> board frames with a bad CRC */
    uint16_t rx_bad;         /* PC -> board bad headers, refused frames */
    uint16_t i2c_err;        /* failed chip reads */
    uint16_t bus_recoveries; /* I2C bus recoveries after a timeout */
    uint8_t chunk; /* which SD_CAL_CHUNK bytes of the record follow (0..SD_CAL_CHUNKS-1) */
    uint8_t data[SD_CAL_CHUNK];
} sd_proto_status;

uint16_t sd_proto_crc16(uint16_t crc, const uint8_t *data, size_t n);

void sd_proto_put_u16(uint8_t *p, uint16_t v);
void sd_proto_put_u32(uint8_t *p, uint32_t v);
void sd_proto_put_f32(uint8_t *p, float v);
uint16_t sd_proto_get_u16(const uint8_t *p);
uint32_t sd_proto_get_u32(const uint8_t *p);
float sd_proto_get_f32(const uint8_t *p);

/* Writes a whole frame into out (len + SD_PROTO_OVERHEAD bytes); returns
 * its size, or 0 if len > SD_PROTO_MAX_PAYLOAD. */
size_t sd_proto_encode(uint8_t *out, uint8_t type, uint16_t seq, uint32_t t_us,
                       const uint8_t *payload, uint8_t len);

/* Expected payload length of a frame type, or 0 for an unknown type (every
 * known type carries a payload). */
int sd_proto_payload_len(uint8_t type);

/* Byte-at-a-time decoder (no heap, for the board's start-up and the
 * harness). Frames with a bad CRC, an unknown type or a wrong length are
 * dropped and counted. A bad header restarts the hunt at once; a bad CRC
 * after the failed frame's bytes (no rescan: a frame that began inside a
 * truncated one is lost; the PC decoder rescans). */
typedef struct {
    uint8_t buf[SD_PROTO_HEADER - 2 + SD_PROTO_MAX_PAYLOAD + 2];
    uint8_t state;
    uint8_t need;
    uint8_t pos;
    uint16_t crc_errors;
    uint16_t bad_headers;
    /* valid after sd_proto_feed returned 1 */
    uint8_t type, len;
    uint16_t seq;
    uint32_t t_us;
    const uint8_t *payload;
} sd_proto_parser;

void sd_proto_parser_init(sd_proto_parser *p);
/* Returns 1 when byte completed a valid frame (fields above), else 0. */
int sd_proto_feed(sd_proto_parser *p, uint8_t byte);

void sd_proto_config_defaults(sd_proto_config *c);
void sd_proto_config_pack(const sd_proto_config *c, uint8_t out[SD_PL_CONFIG]);
/* SD_OK, or SD_ERR_ARG when the length is wrong or a field is out of range
 * (mode, method, rate, NaN). */
int sd_proto_config_unpack(sd_proto_config *c, const uint8_t *in, size_t len);

void sd_proto_hello_pack(const sd_proto_hello *h, uint8_t out[SD_PL_HELLO]);
/* SD_OK, or SD_ERR_ARG for a wrong length */
int sd_proto_hello_unpack(sd_proto_hello *h, const uint8_t *in, size_t len);

/* 1 if Timer1 (16 MHz, prescaler 8 or 64) can pace rate_hz to within
 * 100 ppm and it is within 4..500 Hz, else 0. */
int sd_proto_rate_ok(uint16_t rate_hz, uint32_t f_cpu);

/* identity matrices, zero offsets: what a board without calibration uses */
void sd_proto_calib_defaults(sd_proto_calib *c);
/* the 144-byte record, floats in struct order */
void sd_proto_calib_pack(const sd_proto_calib *c, uint8_t out[SD_CAL_BYTES]);
/* SD_RES_OK, SD_RES_BAD (length, not finite) or SD_RES_SINGULAR (|det| of
 * a matrix outside 0.1..10); c is written only when the result is SD_RES_OK */
int sd_proto_calib_unpack(sd_proto_calib *c, const uint8_t *in, size_t len);
/* CRC-16 of the packed record: the hash in CALIB_ACK and STATUS */
uint16_t sd_proto_calib_hash(const sd_proto_calib *c);

void sd_proto_status_pack(const sd_proto_status *s, uint8_t out[SD_PL_STATUS]);

#ifdef __cplusplus
}
#endif
#endif
