#include "sd_ekf_rw.h"
#include "sd_ekf.h"
#include "sd_kf.h"
#include "sd_quat.h"

#define N7 7

void sd_ekf_rw_default_params(sd_ekf_rw_params *p)
{
    const sd_real rs = SD_PAPER_SQRT_RATE;
    int i;
    /* N = sigma_wn / sqrt(rate); K = sigma_rw * sqrt(rate) */
    p->gyr_noise[0] = SD_PAPER_GYR_WN_X / rs;
    p->gyr_noise[1] = SD_PAPER_GYR_WN_Y / rs;
    p->gyr_noise[2] = SD_PAPER_GYR_WN_Z / rs;
    p->bias_rw[0] = SD_PAPER_GYR_RW_X * rs;
    p->bias_rw[1] = SD_PAPER_GYR_RW_Y * rs;
    p->bias_rw[2] = SD_PAPER_GYR_RW_Z * rs;
    for (i = 0; i < 4; i++)
        p->meas_var[i] = SD_PAPER_MEAS_VAR;
    p->p0 = SD_PAPER_MEAS_VAR;
    p->p0_bias = SD_C(4e-4); /* 0.02 rad/s (~1 deg/s): a MEMS gyro out of the box */
}

void sd_ekf_rw_init(sd_ekf_rw *f, const sd_ekf_rw_params *p)
{
    int i;
    f->par = *p;
    sd_quat_identity(f->x);
    for (i = 4; i < 7; i++)
        f->x[i] = SD_C(0.0);
    for (i = 0; i < 49; i++)
        f->P[i] = SD_C(0.0);
    for (i = 0; i < 3; i++) {
        f->qd[i] = SD_C(0.25) * p->gyr_noise[i] * p->gyr_noise[i];
        f->qd[3 + i] = p->bias_rw[i] * p->bias_rw[i];
    }
    f->meas_ok = sd_kf_meas_var_ok(p->meas_var);
    f->initialized = 0;
}

void sd_ekf_rw_reset(sd_ekf_rw *f, const sd_real q0[4])
{
    int i;
    for (i = 0; i < 4; i++)
        f->x[i] = q0[i];
    sd_quat_normalize(f->x);
    for (i = 4; i < 7; i++)
        f->x[i] = SD_C(0.0);
    for (i = 0; i < 49; i++)
        f->P[i] = SD_C(0.0);
    for (i = 0; i < 7; i++)
        f->P[i * N7 + i] = i < 4 ? f->par.p0 : f->par.p0_bias;
    f->initialized = 1;
}

/* x = [q, b]: dq/dt = 1/2 q (x) [0, w - b], db/dt = noise. eq. 7 exactly for
 * the rate held over the step; eq. 8 in the navigation frame, where the
 * paper's F = [[Omega(w - b)/2, -Xi(q)/2], [0, 0]] leaves the attitude block
 * in place and couples the bias error by -dt/2 R(q), and the body-frame gyro
 * noise is rotated by R(q); sd_kf_predict */
void sd_ekf_rw_predict(sd_ekf_rw *f, const sd_real gyr[3], sd_real dt)
{
    (void)sd_kf_predict(N7, f->x, f->P, f->qd, gyr, dt, 1);
}

int sd_ekf_rw_update(sd_ekf_rw *f, const sd_real z[4])
{
    if (!f->meas_ok)
        return -1;
    return sd_kf_quat_update(N7, f->x, f->P, z, f->par.meas_var);
}

int sd_ekf_rw_step(sd_ekf_rw *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                   const sd_real mag[3], sd_real dt)
{
    sd_real z[4];
    int meas = sd_triad(ref, acc, mag, z) == SD_OK;
    if (!f->initialized) {
        if (!meas)
            return SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
        sd_ekf_rw_reset(f, z);
        return 0;
    }
    return sd_kf_step(N7, f->x, f->P, f->qd, f->meas_ok ? f->par.meas_var : 0, meas ? z : 0, gyr,
                      dt);
}
