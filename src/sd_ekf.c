#include "sd_ekf.h"
#include "sd_kf.h"
#include "sd_quat.h"

void sd_ekf_default_params(sd_ekf_params *p)
{
    /* density N = sigma_per_sample / sqrt(rate) */
    const sd_real k = SD_C(1.0) / SD_PAPER_SQRT_RATE;
    int i;
    p->gyr_noise[0] = SD_PAPER_GYR_WN_X * k;
    p->gyr_noise[1] = SD_PAPER_GYR_WN_Y * k;
    p->gyr_noise[2] = SD_PAPER_GYR_WN_Z * k;
    for (i = 0; i < 4; i++)
        p->meas_var[i] = SD_PAPER_MEAS_VAR;
    p->p0 = SD_PAPER_MEAS_VAR;
}

void sd_ekf_init(sd_ekf *f, const sd_ekf_params *p)
{
    int i;
    f->par = *p;
    sd_quat_identity(f->q);
    for (i = 0; i < 16; i++)
        f->P[i] = SD_C(0.0);
    for (i = 0; i < 3; i++)
        f->qw[i] = SD_C(0.25) * p->gyr_noise[i] * p->gyr_noise[i];
    f->meas_ok = sd_kf_meas_var_ok(p->meas_var);
    f->initialized = 0;
}

void sd_ekf_reset(sd_ekf *f, const sd_real q0[4])
{
    int i;
    for (i = 0; i < 4; i++)
        f->q[i] = q0[i];
    sd_quat_normalize(f->q);
    /* p0 I is the same in every orthonormal frame */
    for (i = 0; i < 16; i++)
        f->P[i] = (i % 5 == 0) ? f->par.p0 : SD_C(0.0);
    f->initialized = 1;
}

/* eq. 7 exactly and eq. 8 in the navigation frame: a rotation of the
 * estimate leaves P alone, and the gyro noise G Q G^T (G = Xi(q)/2 maps the
 * rates onto the body axes) is the body-frame diagonal seen through R(q);
 * sd_kf_predict */
void sd_ekf_predict(sd_ekf *f, const sd_real gyr[3], sd_real dt)
{
    (void)sd_kf_predict(4, f->q, f->P, f->qw, gyr, dt, 1);
}

int sd_ekf_update(sd_ekf *f, const sd_real z[4])
{
    if (!f->meas_ok)
        return -1;
    return sd_kf_quat_update(4, f->q, f->P, z, f->par.meas_var);
}

int sd_ekf_step(sd_ekf *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                const sd_real mag[3], sd_real dt)
{
    sd_real z[4];
    int meas = sd_triad(ref, acc, mag, z) == SD_OK;
    if (!f->initialized) {
        if (!meas)
            return SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
        sd_ekf_reset(f, z);
        return 0;
    }
    return sd_kf_step(4, f->q, f->P, f->qw, f->meas_ok ? f->par.meas_var : 0, meas ? z : 0, gyr,
                      dt);
}
