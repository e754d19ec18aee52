#include "sd_ekf.h"
#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"

void sd_ekf_default_params(sd_ekf_params *p)
{
    /* density N = sigma_per_sample / sqrt(rate) */
    const sd_real k = SD_C(1.0) / SD_SQRT((sd_real)SD_PAPER_RATE_HZ);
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
    f->initialized = 0;
}

void sd_ekf_reset(sd_ekf *f, const sd_real q0[4])
{
    int i;
    for (i = 0; i < 4; i++)
        f->q[i] = q0[i];
    sd_quat_normalize(f->q);
    for (i = 0; i < 16; i++)
        f->P[i] = (i % 5 == 0) ? f->par.p0 : SD_C(0.0);
    f->initialized = 1;
}

void sd_ekf_predict(sd_ekf *f, const sd_real gyr[3], sd_real dt)
{
    sd_real A[16], q[4];
    int i;
    /* eq. 8 at the last estimate: P += dt (F P + P F^T) + Q', F = Omega(w)/2,
     * Q' = G Q G^T dt with G = Xi(q)/2 */
    sd_kf_cov_step(4, f->P, gyr, dt, 0);
    sd_kf_add_gyro_noise(4, f->P, f->q, f->par.gyr_noise, dt);
    /* eq. 7 exactly: the kinematics are linear in q, q+ = exp(Omega dt/2) q */
    sd_kin_transition(gyr, dt, A);
    for (i = 0; i < 4; i++)
        q[i] = A[i * 4] * f->q[0] + A[i * 4 + 1] * f->q[1] + A[i * 4 + 2] * f->q[2] +
               A[i * 4 + 3] * f->q[3];
    for (i = 0; i < 4; i++)
        f->q[i] = q[i];
    sd_quat_normalize(f->q);
}

int sd_ekf_update(sd_ekf *f, const sd_real z[4])
{
    return sd_kf_quat_update(4, f->q, f->P, z, f->par.meas_var);
}

int sd_ekf_step(sd_ekf *f, const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
                const sd_real mag[3], sd_real dt)
{
    sd_real z[4];
    int flags;
    int meas = sd_triad(ref, acc, mag, z) == SD_OK;
    if (!f->initialized) {
        if (!meas)
            return SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
        sd_ekf_reset(f, z);
        return 0;
    }
    flags = sd_kf_input_flags(gyr, dt);
    if (!flags)
        sd_ekf_predict(f, gyr, dt);
    if (!meas)
        flags |= SD_FLAG_NO_MEAS;
    else if (sd_ekf_update(f, z) != 0)
        flags |= SD_FLAG_REJECTED;
    return flags;
}
