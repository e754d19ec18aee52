/* The paper's two EKFs (section 3), one implementation (sd_kf.c) behind two
 * names: sd_ekf, the standard EKF (state = attitude quaternion), and
 * sd_ekf_rw (sd_ekf_rw.h), the augmented EKF (+ three gyro random-walk bias
 * states). Prediction by the gyro kinematics (eq. 1), measurement = the TRIAD
 * quaternion, or the tilt from gravity alone when the magnetometer is
 * missing. docs/filters.md has the model and a settings table. */
#ifndef SD_EKF_H
#define SD_EKF_H

#include "sd_real.h"
#include "sd_status.h"
#include "sd_triad.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Parameters of both filters (sd_ekf ignores bias_rw and p0_bias). */
typedef struct {
    sd_real gyr_noise[3]; /* gyro white-noise density N per body axis, rad/s/sqrt(Hz) */
    sd_real bias_rw[3];   /* ekf_rw: bias random-walk density K, rad/s/sqrt(s) */
    sd_real meas_var[4];  /* R diagonal: variance of the TRIAD quaternion's components
                             (scalar, x, y, z of z (x) q^*: navigation frame, sd_kf.h);
                             > 0, inf ignores that component */
    sd_real p0;           /* initial variance of each quaternion component, > 0 */
    sd_real p0_bias;      /* ekf_rw: initial bias variance, (rad/s)^2, > 0 (at most 1:
                             more is brought to 1 at the first prediction) */
    sd_real gap_noise;    /* density of the angular rate the filter cannot see while a
                             gyro sample is missing (NaN), rad/s/sqrt(Hz), >= 0: the
                             attitude is held and its variance grows by gap_noise^2 dt
                             per axis (rad^2), so the filter is not overconfident when
                             the gyro comes back */
} sd_ekf_params;

/* What init derives from the parameters (private: read through the filter's
 * fields q / x and P only). */
typedef struct {
    sd_real qd[6]; /* N^2 / 4, then K^2: variance per second of the error states */
    sd_real qgap;  /* gap_noise^2 / 4: the same for the vector part, gyro missing */
    sd_real r[4];  /* meas_var */
    sd_real p0, p0_bias;
    unsigned char ok; /* parameters valid (init returned SD_OK) */
} sd_kf_model;

typedef struct {
    sd_real q[4];  /* body -> navigation */
    sd_real P[16]; /* 4x4 row-major, symmetric, in the navigation frame (sd_kf.h;
                      sd_kf_paper_cov gives the paper's) */
    sd_kf_model m;
    int initialized;
} sd_ekf;

/* The paper's values: Table 2 white noise and random walk (per-sample sigmas
 * at 50 Hz turned into densities), R = p0 = 1e-2, p0_bias (1 deg/s)^2, and
 * gap_noise 1 rad/s/sqrt(Hz) (docs/filters.md). */
void sd_kf_default_params(sd_ekf_params *p);
#define sd_ekf_default_params(p) sd_kf_default_params(p)
/* SD_OK, or SD_ERR_ARG for a parameter out of its range (a meas_var <= 0 or
 * NaN, p0 <= 0, a negative or non-finite noise density): the filter then
 * never initialises (every step: SD_FLAG_NOT_INIT | SD_FLAG_REJECTED). */
int sd_ekf_init(sd_ekf *f, const sd_ekf_params *p);
/* attitude q0, P = p0 I */
void sd_ekf_reset(sd_ekf *f, const sd_real q0[4]);
/* prediction alone (a NaN gyro: held, P grown by gap_noise); SD_FLAG_* */
int sd_ekf_predict(sd_ekf *f, const sd_real gyr[3], sd_real dt);
/* update alone with a TRIAD quaternion; 0 or SD_FLAG_REJECTED */
int sd_ekf_update(sd_ekf *f, const sd_real z[4]);
/* One sample: predict, then update with TRIAD, or with the tilt from gravity
 * alone when mag is NULL or unusable (SD_FLAG_NO_MAG: heading from the gyro,
 * its variance left to grow); the first usable sample initialises (without a
 * magnetometer at yaw 0, heading variance 1: unknown). Returns SD_FLAG_* bits. */
int sd_ekf_step(sd_ekf *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                const sd_real *mag, sd_real dt);

/* What a user reads: the attitude [w, x, y, z], body -> navigation. SD_OK, or
 * SD_ERR_NOT_INIT before the first usable sample (q is then the identity). */
static inline int sd_ekf_get_quat(const sd_ekf *f, sd_real q[4])
{
    return sd_get_state(f->q, f->initialized, 4, SD_C(1.0), q);
}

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
