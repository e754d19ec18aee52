/* Batch entry points: loop over n samples in C (the Python binding and the
 * benchmarks call these; no per-sample work in the host language).
 * Arrays are row-major: t[n], gyr/acc/mag[n*3], q[n*4], flags[n].
 * dt of sample k is t[k] - t[k-1]; dt of sample 0 is dt0: 0 for a first call
 * (the first sample initialises), t[0] - (the previous call's last t) for a
 * call that continues the previous one (a log processed in chunks: the filter
 * state carried over, the outputs are those of one call over all samples).
 * Rows without an estimate yet get NaN and SD_FLAG_NOT_INIT.
 * mag may be NULL: no magnetometer (6-axis data); the attitude then comes
 * from gravity alone with the heading from the gyro (SD_FLAG_NO_MAG). */
#ifndef SD_BATCH_H
#define SD_BATCH_H

#include <stddef.h>

#include "sd_ekf.h"
#include "sd_ekf_rw.h"
#include "sd_kinematics.h"
#include "sd_mekf.h"
#include "sd_triad.h"

#ifdef __cplusplus
extern "C" {
#endif

/* TRIAD per sample. Without a usable magnetometer (NULL, NaN, zero): the
 * tilt from gravity, the heading held from the last attitude (yaw 0 before
 * any; SD_FLAG_NO_MAG); with no usable accelerometer either the last
 * attitude is held (SD_FLAG_NO_MEAS). last0: the attitude held from a
 * previous call (its last estimate), NULL = none yet. */
void sd_batch_triad(const sd_triad_ref *ref, const sd_real *last0, size_t n, const sd_real *acc,
                    const sd_real *mag, sd_real *q, unsigned char *flags);
/* Gyro kinematics from q0 (non-NULL), or from the first valid TRIAD, or,
 * with mag NULL, from the first tilt from gravity at yaw 0 (SD_FLAG_NO_MAG
 * on that sample). dt0 == 0: q0 is the attitude at sample 0 (nothing is
 * integrated there). dt0 != 0 (a continuing call): q0 is the previous call's
 * last estimate (NULL: none yet) and sample 0 is a step of dt0 from it,
 * flagged SD_FLAG_BAD_DT unless positive, as inside one call; a zero first
 * step of a continuing call is passed as SD_BATCH_BAD_DT0. */
#define SD_BATCH_BAD_DT0 (-SD_C(1.0))
void sd_batch_gyro(const sd_triad_ref *ref, const sd_real *q0, sd_real dt0, size_t n,
                   const sd_real *t, const sd_real *gyr, const sd_real *acc, const sd_real *mag,
                   sd_real *q, unsigned char *flags);
/* f carries the state: a continuing call passes the f of the previous one */
void sd_batch_ekf(sd_ekf *f, const sd_triad_ref *ref, sd_real dt0, size_t n, const sd_real *t,
                  const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                  unsigned char *flags);
/* bias may be NULL; else n*3 estimated gyro biases */
void sd_batch_ekf_rw(sd_ekf_rw *f, const sd_triad_ref *ref, sd_real dt0, size_t n, const sd_real *t,
                     const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                     sd_real *bias, unsigned char *flags);
/* the mekf: q is what sd_mekf_get_quat reports (the output timing applied); bias may be
 * NULL */
void sd_batch_mekf(sd_mekf *f, sd_real dt0, size_t n, const sd_real *t, const sd_real *gyr,
                   const sd_real *acc, const sd_real *mag, sd_real *q, sd_real *bias,
                   unsigned char *flags);

#ifdef __cplusplus
}
#endif
#endif
