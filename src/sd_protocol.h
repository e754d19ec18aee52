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

#ifdef __cplusplus
extern "C" {
#endif

#define SD_PROTO_VERSION 1
#define SD_PROTO_SYNC0 0xA5
#define SD_PROTO_SYNC1 0x5A
#define SD_PROTO_HEADER 10 /* sync, type, len, seq, t_us */
#define SD_PROTO_OVERHEAD 12
#define SD_PROTO_MAX_PAYLOAD 104
#define SD_PROTO_MAX_FRAME (SD_PROTO_MAX_PAYLOAD + SD_PROTO_OVERHEAD)

/* frame types; the payload length of each is fixed */
enum sd_proto_type {
    SD_PT_HELLO = 0x01,      /* board -> PC at start-up */
    SD_PT_CONFIG = 0x02,     /* PC -> board: configuration */
    SD_PT_CONFIG_ACK = 0x03, /* board -> PC: source u8 + the configuration in use */
    SD_PT_RAW = 0x10,        /* board -> PC: one sample of raw counts */
    SD_PT_EST = 0x11         /* board -> PC: raw counts + on-board quaternion */
};

#define SD_PL_HELLO 20
#define SD_PL_CONFIG 102
#define SD_PL_CONFIG_ACK (1 + SD_PL_CONFIG)
#define SD_PL_RAW 21
#define SD_PL_EST 41

/* estimation modes (protocol ids; the firmware's mode table maps them) */
enum sd_proto_mode { SD_MODE_RAW = 0, SD_MODE_EKF = 1, SD_MODE_EKF_RW = 2, SD_MODE_MEKF = 3 };

/* where the board's configuration came from (CONFIG_ACK) */
enum sd_proto_cfg_src { SD_CFG_DEFAULT = 0, SD_CFG_FRAME = 1, SD_CFG_EEPROM = 2 };

/* status bits of RAW/EST frames (sensor side) */
#define SD_ST_ACC_ERR 0x01 /* I2C read failed, counts are stale */
#define SD_ST_GYR_ERR 0x02
#define SD_ST_MAG_ERR 0x04
#define SD_ST_MAG_OVF 0x08 /* HMC5883L reported overflow (-4096) */

/* Configuration: reference field and magnetometer calibration reach the
 * board here, not by rebuilding. Filter parameters <= 0 mean "firmware
 * default" (sd_ekf_default_params / sd_ekf_rw_default_params). */
typedef struct {
    uint8_t mode;         /* enum sd_proto_mode */
    uint8_t triad_method; /* sd_triad_method */
    uint16_t rate_hz;     /* sample rate, timer-paced */
    uint8_t save;         /* bit 0: store in EEPROM for later boots */
    uint8_t frame;        /* sd_frame: 0 NED, 1 ENU */
    float mag_ref[3];     /* reference field in the navigation frame, uT */
    float mag_offset[3];  /* hard iron, uT (subtracted first) */
    float mag_soft[9];    /* soft iron, row-major: m = S (m_raw - offset) */
    float gyr_noise[3];   /* gyro white-noise density, rad/s/sqrt(Hz) */
    float bias_rw[3];     /* gyro bias random walk, rad/s/sqrt(s) */
    float meas_var;       /* TRIAD quaternion variance (R diagonal) */
    float p0;             /* initial quaternion-component variance */
    float p0_bias;        /* initial bias variance, (rad/s)^2 */
} sd_proto_config;

/* HELLO: what the board is and how to scale its counts to SI */
typedef struct {
    uint8_t proto;    /* SD_PROTO_VERSION */
    uint8_t fw;       /* firmware version */
    uint8_t chips;    /* bit 0 ADXL345, 1 ITG-3200, 2 HMC5883L: identity OK */
    uint8_t modes;    /* bit per supported mode id */
    uint32_t f_cpu;   /* Hz */
    float acc_lsb;    /* m/s^2 per count */
    float gyr_lsb;    /* rad/s per count */
    float mag_lsb;    /* uT per count */
} sd_proto_hello;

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

/* Expected payload length of a frame type, or -1 for an unknown type. */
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
/* Returns 0, or -1 when a field is out of range (mode, method, rate, NaN). */
int sd_proto_config_unpack(sd_proto_config *c, const uint8_t *in, size_t len);

void sd_proto_hello_pack(const sd_proto_hello *h, uint8_t out[SD_PL_HELLO]);
int sd_proto_hello_unpack(sd_proto_hello *h, const uint8_t *in, size_t len);

#ifdef __cplusplus
}
#endif
#endif
