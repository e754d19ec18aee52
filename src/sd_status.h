/* Status codes and per-sample flags shared by every estimator. */
#ifndef SD_STATUS_H
#define SD_STATUS_H

#include "sd_real.h"

enum sd_status {
    SD_OK = 0,
    SD_ERR_NAN = 1,      /* an input component is NaN or infinite */
    SD_ERR_ZERO_ACC = 2, /* accelerometer vector (or its reference) has no length */
    SD_ERR_ZERO_MAG = 3, /* magnetometer vector (or its reference) has no length */
    SD_ERR_PARALLEL = 4, /* the two vectors are (anti)parallel: no attitude */
    SD_ERR_ARG = 5,      /* invalid argument (size, method, dt) */
    SD_ERR_NOT_INIT = 6  /* no estimate yet (a getter's output is then the identity / zero) */
};

/* Per-sample flags written by the filters and the batch loops (bit mask). */
#define SD_FLAG_NO_MEAS 0x01  /* acc/mag unusable: prediction only */
#define SD_FLAG_NOT_INIT 0x02 /* no attitude yet: output is NaN */
#define SD_FLAG_BAD_GYRO 0x04 /* gyro unusable: attitude held */
#define SD_FLAG_BAD_DT 0x08   /* time step <= 0 or not finite: no prediction */
#define SD_FLAG_REJECTED 0x10 /* measurement gated out by the filter */
#define SD_FLAG_NO_MAG 0x20   /* no usable magnetometer: tilt-only update, heading from the gyro */
#define SD_FLAG_REST 0x40     /* rest detected */
#define SD_FLAG_MAG_DIST 0x80 /* magnetic field disturbed: heading update down-weighted or gated */

/* The getters' one body: the n values of src once initialised, else first, 0, 0...
 * (the identity quaternion with first = 1, a zero bias with 0). SD_OK or
 * SD_ERR_NOT_INIT. */
static inline int sd_get_state(const sd_real *src, int initialized, int n, sd_real first,
                               sd_real *out)
{
    int i;
    for (i = 0; i < n; i++)
        out[i] = initialized ? src[i] : (i == 0 ? first : SD_C(0.0));
    return initialized ? SD_OK : SD_ERR_NOT_INIT;
}

#endif
