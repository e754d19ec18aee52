/* The firmware's estimation modes: one table entry per mode, so adding a
 * filter (e.g. sd_mekf) is one union member + one entry in modes.c. Plain C
 * so the bench ELF (sim/hil/bench_main.c) times exactly what the sketch runs. */
#ifndef FW_MODES_H
#define FW_MODES_H

#include <stdint.h>
#include <strapdown.h>
#include <sd_protocol.h>
#ifdef FW_WITH_MEKF
#include <sd_mekf.h>
#endif

#ifdef __cplusplus
extern "C" {
#endif

typedef union {
    sd_ekf ekf;
    sd_ekf_rw ekf_rw;
#ifdef FW_WITH_MEKF
    sd_mekf mekf;
#endif
} fw_filter;

typedef struct {
    uint8_t id;       /* enum sd_proto_mode */
    uint8_t has_bias; /* 1: the filter estimates the gyro bias itself (no
                         offset refresh at rest on the board) */
    /* filter parameters from the configuration (<= 0: firmware default) */
    void (*init)(fw_filter *f, const sd_proto_config *c);
    /* one sample: TRIAD + filter; q receives the estimate (NaN before the
     * first attitude). Returns SD_FLAG_* bits. */
    int (*step)(fw_filter *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                const sd_real mag[3], sd_real dt, sd_real q[4]);
} fw_mode;

/* the first entry is the image's default mode (no CONFIG, no EEPROM copy) */
extern const fw_mode fw_modes[];
extern const uint8_t fw_mode_count;

/* NULL for raw streaming or an unknown id */
const fw_mode *fw_mode_find(uint8_t id);
/* bit per supported id, for HELLO (raw always supported) */
uint8_t fw_mode_mask(void);

#ifdef __cplusplus
}
#endif
#endif
