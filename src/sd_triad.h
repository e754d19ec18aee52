/* TRIAD attitude from two vector observations (paper section 2.2).
 * Observation 1 is the accelerometer's specific force, observation 2 the
 * magnetometer. The reference side is precomputed once (sd_triad_ref_init),
 * which also saves cycles on the Uno. */
#ifndef SD_TRIAD_H
#define SD_TRIAD_H

#include "sd_real.h"
#include "sd_status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef enum {
    SD_TRIAD_BALANCED = 0,     /* the paper's TRIAD3, eq. 4: errors shared */
    SD_TRIAD_GRAVITY_FIRST = 1 /* classic TRIAD: acc exact, mag fixes heading */
} sd_triad_method;

typedef enum { SD_FRAME_NED = 0, SD_FRAME_ENU = 1 } sd_frame;

typedef struct {
    sd_real M[9];  /* reference triad as columns (row-major 3x3) */
    sd_real qM[4]; /* the same as a quaternion */
    sd_real a[3];  /* acc_ref: "up" for the tilt from gravity alone */
    sd_triad_method method;
    sd_real min_sin; /* |b1 x b2| below this is degenerate */
} sd_triad_ref;

/* Specific-force direction at rest in the navigation frame:
 * NED [0, 0, -1] (the accelerometer reads "up"), ENU [0, 0, 1]. */
void sd_frame_acc_ref(sd_frame frame, sd_real out[3]);

/* acc_ref, mag_ref: reference vectors in the navigation frame (any length).
 * Returns SD_OK or an error (zero, NaN or parallel references). */
int sd_triad_ref_init(sd_triad_ref *ref, const sd_real acc_ref[3], const sd_real mag_ref[3],
                      sd_triad_method method);

/* q: body -> navigation attitude, w >= 0, unit to round-off, not
 * renormalised: a few ulps, but near the degeneracy threshold (observations
 * within a few tenths of a degree of parallel) the float triad's axes are
 * orthogonal only to ~eps / sin, and |q| - 1 reaches ~3e-5. Returns SD_OK,
 * or an error code when the measurement is unusable; q is then left
 * untouched (never NaN). */
int sd_triad(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3], sd_real q[4]);

/* Tilt from gravity alone (no magnetometer). With q_prior: q = d (x)
 * q_prior, d the smallest rotation (about a horizontal axis) that turns the
 * measured specific force, seen through q_prior, onto the reference a: the
 * tilt measured, the heading q_prior's (d has no vertical component). With
 * q_prior NULL: the tilt with yaw 0 (the body x axis, projected on the
 * horizontal, along the navigation x axis: ZYX yaw = 0; SD_ERR_PARALLEL
 * looking straight up or down, where yaw is undefined). The heading is only
 * meaningful for a reference along the navigation z axis (NED, ENU: as
 * sd_frame_acc_ref gives). Returns SD_OK, or SD_ERR_NAN / SD_ERR_ZERO_ACC /
 * SD_ERR_PARALLEL (q untouched). */
int sd_triad_tilt(const sd_triad_ref *ref, const sd_real acc[3], const sd_real *q_prior,
                  sd_real q[4]);

/* The same with the rotation matrix (body -> navigation). */
int sd_triad_dcm(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3], sd_real R[9]);

#ifdef __cplusplus
}
#endif
#endif
