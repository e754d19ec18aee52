/* The paper's augmented EKF (section 3): quaternion + 3 gyro random-walk
 * (bias) states; process noise 6x6 (gyro white noise, bias-driving noise).
 * The same implementation as sd_ekf (sd_kf.c) with the bias block. */
#ifndef SD_EKF_RW_H
#define SD_EKF_RW_H

#include "sd_ekf.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef sd_ekf_params sd_ekf_rw_params;

typedef struct {
    sd_real x[7];  /* q (4, body -> navigation), gyro bias b (3, rad/s) */
    sd_real P[49]; /* 7x7 row-major, symmetric, in the navigation frame (sd_kf.h) */
    sd_kf_model m;
    int initialized;
} sd_ekf_rw;

#define sd_ekf_rw_default_params(p) sd_kf_default_params(p)
/* as sd_ekf_init; also p0_bias <= 0 or a bad bias_rw is SD_ERR_ARG */
int sd_ekf_rw_init(sd_ekf_rw *f, const sd_ekf_rw_params *p);
/* attitude q0, bias 0, P = diag(p0 I, p0_bias I) */
void sd_ekf_rw_reset(sd_ekf_rw *f, const sd_real q0[4]);
int sd_ekf_rw_predict(sd_ekf_rw *f, const sd_real gyr[3], sd_real dt);
int sd_ekf_rw_update(sd_ekf_rw *f, const sd_real z[4]);
/* as sd_ekf_step */
int sd_ekf_rw_step(sd_ekf_rw *f, const sd_triad_ref *ref, const sd_real gyr[3],
                   const sd_real acc[3], const sd_real *mag, sd_real dt);

/* The attitude [w, x, y, z] (body -> navigation) and the gyro bias (rad/s, body
 * frame). SD_OK, or SD_ERR_NOT_INIT before the first usable sample (identity, zero). */
static inline int sd_ekf_rw_get_quat(const sd_ekf_rw *f, sd_real q[4])
{
    return sd_get_state(f->x, f->initialized, 4, SD_C(1.0), q);
}

static inline int sd_ekf_rw_get_bias(const sd_ekf_rw *f, sd_real b[3])
{
    return sd_get_state(f->x + 4, f->initialized, 3, SD_C(0.0), b);
}

#ifdef __cplusplus
}
#endif
#endif
