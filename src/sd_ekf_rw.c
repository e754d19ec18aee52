/* sd_ekf_rw: the one implementation (sd_kf.c) with n = 7 (+ gyro bias). */
#include "sd_ekf_rw.h"
#include "sd_kf.h"

int sd_ekf_rw_init(sd_ekf_rw *f, const sd_ekf_rw_params *p)
{
    return sd_kf_init(7, f->x, f->P, &f->m, &f->initialized, p);
}

void sd_ekf_rw_reset(sd_ekf_rw *f, const sd_real q0[4])
{
    sd_kf_reset(7, f->x, f->P, &f->m, q0, 1);
    f->initialized = 1;
}

int sd_ekf_rw_predict(sd_ekf_rw *f, const sd_real gyr[3], sd_real dt)
{
    return sd_kf_predict(7, f->x, f->P, &f->m, gyr, dt, 1);
}

int sd_ekf_rw_update(sd_ekf_rw *f, const sd_real z[4])
{
    return sd_kf_quat_update(7, f->x, f->P, z, f->m.ok ? f->m.r : 0);
}

int sd_ekf_rw_step(sd_ekf_rw *f, const sd_triad_ref *ref, const sd_real gyr[3],
                   const sd_real acc[3], const sd_real *mag, sd_real dt)
{
    return sd_kf_step(7, f->x, f->P, &f->m, &f->initialized, ref, gyr, acc, mag, dt);
}
