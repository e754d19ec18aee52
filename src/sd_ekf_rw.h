/* The paper's augmented EKF (section 3): quaternion + 3 gyro random-walk
 * (bias) states; process noise 6x6 (gyro white noise, bias-driving noise). */
#ifndef SD_EKF_RW_H
#define SD_EKF_RW_H

#include "sd_real.h"
#include "sd_status.h"
#include "sd_triad.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    sd_real gyr_noise[3]; /* gyro white-noise density N, rad/s/sqrt(Hz) */
    sd_real bias_rw[3];   /* bias random-walk density K, rad/s/sqrt(s) */
    sd_real meas_var[4];  /* R diagonal for the TRIAD quaternion (as sd_ekf_params) */
    sd_real p0;           /* initial quaternion-component variance */
    sd_real p0_bias;      /* initial bias variance, (rad/s)^2 (at most 1: more is
                             brought to 1 at the first prediction, sd_kf.h) */
} sd_ekf_rw_params;

typedef struct {
    sd_real x[7];  /* q (4, body -> navigation), gyro bias b (3, rad/s) */
    sd_real P[49]; /* 7x7 row-major, symmetric, in the navigation frame (sd_kf.h) */
    sd_real qd[6]; /* N^2 / 4 and K^2: variance per second of the error states */
    sd_ekf_rw_params par;
    int meas_ok; /* meas_var usable (checked at init; else updates are rejected) */
    int initialized;
} sd_ekf_rw;

void sd_ekf_rw_default_params(sd_ekf_rw_params *p);
void sd_ekf_rw_init(sd_ekf_rw *f, const sd_ekf_rw_params *p);
void sd_ekf_rw_reset(sd_ekf_rw *f, const sd_real q0[4]);
void sd_ekf_rw_predict(sd_ekf_rw *f, const sd_real gyr[3], sd_real dt);
int sd_ekf_rw_update(sd_ekf_rw *f, const sd_real z[4]);
int sd_ekf_rw_step(sd_ekf_rw *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                   const sd_real mag[3], sd_real dt);

#ifdef __cplusplus
}
#endif
#endif
