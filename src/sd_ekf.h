/* The paper's standard EKF (section 3): state = attitude quaternion,
 * prediction by the gyro kinematics (eq. 1), measurement = TRIAD quaternion. */
#ifndef SD_EKF_H
#define SD_EKF_H

#include "sd_real.h"
#include "sd_status.h"
#include "sd_triad.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    sd_real gyr_noise[3]; /* gyro white-noise density N per axis, rad/s/sqrt(Hz) */
    sd_real meas_var[4];  /* R diagonal: variance of the TRIAD quaternion's components
                             (scalar, x, y, z of z (x) q^*: navigation frame, sd_kf.h) */
    sd_real p0;           /* initial variance of each quaternion component */
} sd_ekf_params;

typedef struct {
    sd_real q[4];  /* body -> navigation */
    sd_real P[16]; /* 4x4 row-major, symmetric, in the navigation frame (sd_kf.h;
                      sd_kf_paper_cov gives the paper's) */
    sd_real qw[3]; /* N^2 / 4: quaternion variance per second from gyro noise */
    sd_ekf_params par;
    int meas_ok; /* meas_var usable (checked at init; else updates are rejected) */
    int initialized;
} sd_ekf;

/* The paper's values: Table 2 white noise (per-sample sigma at 50 Hz turned
 * into a density), R = 1e-2 I. */
void sd_ekf_default_params(sd_ekf_params *p);
void sd_ekf_init(sd_ekf *f, const sd_ekf_params *p);
void sd_ekf_reset(sd_ekf *f, const sd_real q0[4]);
void sd_ekf_predict(sd_ekf *f, const sd_real gyr[3], sd_real dt);
int sd_ekf_update(sd_ekf *f, const sd_real z[4]);
/* One sample: TRIAD, then predict + update (or initialise from TRIAD).
 * Returns SD_FLAG_* bits. */
int sd_ekf_step(sd_ekf *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                const sd_real mag[3], sd_real dt);

/* Table 2 of the paper (rad/s, per-sample at 50 Hz), shared with ekf_rw. */
#define SD_PAPER_RATE_HZ 50
#define SD_PAPER_SQRT_RATE SD_C(7.0710678118654752) /* sqrt(50): a constant, no libm call */
#define SD_PAPER_GYR_WN_X SD_C(1.121e-3)
#define SD_PAPER_GYR_WN_Y SD_C(1.046e-3)
#define SD_PAPER_GYR_WN_Z SD_C(9.539e-4)
#define SD_PAPER_GYR_RW_X SD_C(3.873e-5)
#define SD_PAPER_GYR_RW_Y SD_C(8.669e-5)
#define SD_PAPER_GYR_RW_Z SD_C(1.019e-5)
#define SD_PAPER_MEAS_VAR SD_C(1e-2)

#ifdef __cplusplus
}
#endif
#endif
