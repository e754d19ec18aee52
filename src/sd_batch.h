/* Batch entry points: loop over n samples in C (the Python binding and the
 * benchmarks call these; no per-sample work in the host language).
 * Arrays are row-major: t[n], gyr/acc/mag[n*3], q[n*4], flags[n].
 * dt of sample k is t[k] - t[k-1]; the first sample initialises.
 * Rows without an estimate yet get NaN and SD_FLAG_NOT_INIT.
 * mag may be NULL: no magnetometer (6-axis data); the attitude then comes
 * from gravity alone with the heading from the gyro (SD_FLAG_NO_MAG). */
#ifndef SD_BATCH_H
#define SD_BATCH_H

#include <stddef.h>

#include "sd_ekf.h"
#include "sd_ekf_rw.h"
#include "sd_kinematics.h"
#include "sd_triad.h"

#ifdef __cplusplus
extern "C" {
#endif

/* TRIAD per sample. Without a usable magnetometer (NULL, NaN, zero): the
 * tilt from gravity, the heading held from the last attitude (yaw 0 before
 * any; SD_FLAG_NO_MAG); with no usable accelerometer either the last
 * attitude is held (SD_FLAG_NO_MEAS). */
void sd_batch_triad(const sd_triad_ref *ref, size_t n, const sd_real *acc, const sd_real *mag,
                    sd_real *q, unsigned char *flags);
/* Gyro kinematics from q0 (non-NULL), or from the first valid TRIAD, or,
 * with mag NULL, from the first tilt from gravity at yaw 0 (SD_FLAG_NO_MAG
 * on that sample). */
void sd_batch_gyro(const sd_triad_ref *ref, const sd_real *q0, size_t n, const sd_real *t,
                   const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                   unsigned char *flags);
void sd_batch_ekf(sd_ekf *f, const sd_triad_ref *ref, size_t n, const sd_real *t,
                  const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                  unsigned char *flags);
/* bias may be NULL; else n*3 estimated gyro biases */
void sd_batch_ekf_rw(sd_ekf_rw *f, const sd_triad_ref *ref, size_t n, const sd_real *t,
                     const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                     sd_real *bias, unsigned char *flags);

#ifdef __cplusplus
}
#endif
#endif
