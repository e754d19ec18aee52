/* sd_ekf: the one implementation (sd_kf.c) with n = 4. */
#include "sd_ekf.h"
#include "sd_kf.h"

int sd_ekf_init(sd_ekf *f, const sd_ekf_params *p)
{
    return sd_kf_init(4, f->q, f->P, &f->m, &f->initialized, p);
}

void sd_ekf_reset(sd_ekf *f, const sd_real q0[4])
{
    sd_kf_reset(4, f->q, f->P, &f->m, q0, 1);
    f->initialized = 1;
}

int sd_ekf_predict(sd_ekf *f, const sd_real gyr[3], sd_real dt)
{
    return sd_kf_predict(4, f->q, f->P, &f->m, gyr, dt, 1);
}

int sd_ekf_update(sd_ekf *f, const sd_real z[4])
{
    return sd_kf_quat_update(4, f->q, f->P, z, f->m.ok ? f->m.r : 0);
}

int sd_ekf_step(sd_ekf *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                const sd_real *mag, sd_real dt)
{
    return sd_kf_step(4, f->q, f->P, &f->m, &f->initialized, ref, gyr, acc, mag, dt);
}
