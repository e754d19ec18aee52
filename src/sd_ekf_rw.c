#include "sd_ekf_rw.h"
#include "sd_ekf.h"
#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"

#define N7 7

void sd_ekf_rw_default_params(sd_ekf_rw_params *p)
{
    const sd_real rs = SD_SQRT((sd_real)SD_PAPER_RATE_HZ);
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

void sd_ekf_rw_predict(sd_ekf_rw *f, const sd_real gyr[3], sd_real dt)
{
    /* x = [q, b]: dq/dt = 1/2 Omega(w - b) q = 1/2 Xi(q) (w - b), db/dt = noise.
     * eq. 8 at the last estimate: F = [[Omega(w - b)/2, -Xi(q)/2], [0, 0]],
     * P += dt (F P + P F^T) + diag(G Qw G^T, Qb) dt. */
    sd_real w[3], A[16], B[12], q[4];
    int i;
    for (i = 0; i < 3; i++)
        w[i] = gyr[i] - f->x[4 + i];
    sd_kin_xi(f->x, B);
    for (i = 0; i < 12; i++)
        B[i] *= SD_C(-0.5) * dt;
    sd_kf_cov_step(N7, f->P, w, dt, B);
    sd_kf_add_gyro_noise(N7, f->P, f->x, f->par.gyr_noise, dt);
    for (i = 0; i < 3; i++)
        f->P[(4 + i) * N7 + 4 + i] += f->par.bias_rw[i] * f->par.bias_rw[i] * dt;
    /* eq. 7 exactly, for the rate held over the step */
    sd_kin_transition(w, dt, A);
    for (i = 0; i < 4; i++)
        q[i] = A[i * 4] * f->x[0] + A[i * 4 + 1] * f->x[1] + A[i * 4 + 2] * f->x[2] +
               A[i * 4 + 3] * f->x[3];
    for (i = 0; i < 4; i++)
        f->x[i] = q[i];
    sd_quat_normalize(f->x);
}

int sd_ekf_rw_update(sd_ekf_rw *f, const sd_real z[4])
{
    return sd_kf_quat_update(N7, f->x, f->P, z, f->par.meas_var);
}

int sd_ekf_rw_step(sd_ekf_rw *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                   const sd_real mag[3], sd_real dt)
{
    sd_real z[4];
    int flags;
    int meas = sd_triad(ref, acc, mag, z) == SD_OK;
    if (!f->initialized) {
        if (!meas)
            return SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
        sd_ekf_rw_reset(f, z);
        return 0;
    }
    flags = sd_kf_input_flags(gyr, dt);
    if (!flags)
        sd_ekf_rw_predict(f, gyr, dt);
    if (!meas)
        flags |= SD_FLAG_NO_MEAS;
    else if (sd_ekf_rw_update(f, z) != 0)
        flags |= SD_FLAG_REJECTED;
    return flags;
}
