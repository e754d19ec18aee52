/* Online magnetometer offset: a magnet or iron fixed to the sensor after its
 * calibration adds a body-fixed offset o to every field sample. While the
 * sensor turns, the samples then lie on a sphere |m - o| = |B| that is not
 * centred at zero: a 4-state Kalman filter on |m|^2 = 2 m.o + c (c = |B|^2 -
 * |o|^2, linear in (o, c); no attitude needed) follows o. The correction is
 * used only while it makes the field's norm clearly more consistent than
 * the raw field's (a spatially inhomogeneous field, which no offset
 * explains, leaves the raw field in use). */
#ifndef SD_MAGOFF_H
#define SD_MAGOFF_H

#include "sd_real.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    sd_real o[3], c;        /* offset (field units) and |B|^2 - |o|^2 */
    sd_real P[16];          /* 4x4 row-major covariance of (o, c) */
    sd_real nr, vr, nc, vc; /* low-passed norm and its variance: raw, corrected */
    int use, started;       /* use: the corrected field is the one to fuse */
} sd_magoff;

void sd_magoff_init(sd_magoff *t);
/* One field sample (finite). rw: random walk of the offset, fraction of |B|
 * per sqrt(s); noise: the field's norm noise, fraction of |B|; gate: the
 * correction is taken up only when the raw norm scatters by more (fraction
 * of |B|), i.e. when the raw field would be gated out; tau: s, the window of
 * the consistency check. Returns 1 when `use` changed. */
int sd_magoff_step(sd_magoff *t, const sd_real mag[3], sd_real dt, sd_real rw, sd_real noise,
                   sd_real gate, sd_real tau);

#ifdef __cplusplus
}
#endif
#endif
