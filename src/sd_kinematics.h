/* Attitude kinematics, paper eq. 1: dq/dt = 1/2 Omega(w) q = 1/2 q (x) [0, w],
 * w the body angular rate (rad/s). Propagated exactly for a rate held
 * constant over the step (closed-form exponential, not an Euler step). */
#ifndef SD_KINEMATICS_H
#define SD_KINEMATICS_H

#include "sd_real.h"
#include "sd_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* The 4x4 transition A = exp(1/2 Omega(w) dt) (row-major), so q+ = A q. */
void sd_kin_transition(const sd_real w[3], sd_real dt, sd_real A[16]);
/* The step's rotation d = exp([0, th / 2]) for the rotation vector th = w dt,
 * so q+ = q (x) d. */
void sd_kin_delta(const sd_real th[3], sd_real d[4]);
/* q <- q (x) exp([0, w dt / 2]), renormalised. */
void sd_kin_step(sd_real q[4], const sd_real w[3], sd_real dt);
/* Xi(q), 4x3 row-major, with Omega(w) q = Xi(q) w: maps a rate error into
 * a quaternion-derivative error (the paper's G(q) up to the factor 1/2). */
void sd_kin_xi(const sd_real q[4], sd_real Xi[12]);

/* Gyro-only estimator: kinematics from an initial condition. */
typedef struct {
    sd_real q[4];
    int initialized;
} sd_gyro;

void sd_gyro_init(sd_gyro *g);
void sd_gyro_set(sd_gyro *g, const sd_real q0[4]);
/* the attitude [w, x, y, z]; SD_OK, or SD_ERR_NOT_INIT before sd_gyro_set (identity) */
static inline int sd_gyro_get_quat(const sd_gyro *g, sd_real q[4])
{
    return sd_get_state(g->q, g->initialized, 4, SD_C(1.0), q);
}

#ifdef __cplusplus
}
#endif
#endif
