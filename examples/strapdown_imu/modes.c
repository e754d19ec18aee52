#include "modes.h"

#if !defined(FW_NO_EKF) || !defined(FW_NO_EKF_RW)
/* configuration values > 0 replace the core's defaults */
static void override(sd_real *dst, const float *src, uint8_t n, uint8_t stride)
{
    uint8_t i;
    for (i = 0; i < n; i++)
        if (src[i * stride] > 0.0f)
            dst[i] = (sd_real)src[i * stride];
}
#endif

/* the getter's attitude, NaN before the first estimate (the frame's "none yet") */
static void nan_unless_ok(int status, sd_real q[4])
{
    int i;
    if (status != SD_OK)
        for (i = 0; i < 4; i++)
            q[i] = (sd_real)NAN;
}

#ifndef FW_NO_EKF
static void ekf_init(fw_filter *f, const sd_proto_config *c)
{
    sd_ekf_params p;
    sd_ekf_default_params(&p);
    override(p.gyr_noise, c->gyr_noise, 3, 1);
    override(p.meas_var, &c->meas_var, 4, 0);
    override(&p.p0, &c->p0, 1, 1);
    sd_ekf_init(&f->ekf, &p);
}

static int ekf_step(fw_filter *f, const sd_triad_ref *ref, const sd_real gyr[3],
                    const sd_real acc[3], const sd_real mag[3], sd_real dt, sd_real q[4])
{
    int fl = sd_ekf_step(&f->ekf, ref, gyr, acc, mag, dt);
    nan_unless_ok(sd_ekf_get_quat(&f->ekf, q), q);
    return fl;
}

#endif

#ifndef FW_NO_EKF_RW
static void ekf_rw_init(fw_filter *f, const sd_proto_config *c)
{
    sd_ekf_rw_params p;
    sd_ekf_rw_default_params(&p);
    override(p.gyr_noise, c->gyr_noise, 3, 1);
    override(p.bias_rw, c->bias_rw, 3, 1);
    override(p.meas_var, &c->meas_var, 4, 0);
    override(&p.p0, &c->p0, 1, 1);
    override(&p.p0_bias, &c->p0_bias, 1, 1);
    sd_ekf_rw_init(&f->ekf_rw, &p);
}

static int ekf_rw_step(fw_filter *f, const sd_triad_ref *ref, const sd_real gyr[3],
                       const sd_real acc[3], const sd_real mag[3], sd_real dt, sd_real q[4])
{
    int fl = sd_ekf_rw_step(&f->ekf_rw, ref, gyr, acc, mag, dt);
    nan_unless_ok(sd_ekf_rw_get_quat(&f->ekf_rw, q), q);
    return fl;
}
#endif

#ifdef FW_WITH_MEKF
/* the multiplicative EKF with its own defaults; it takes the
 * reference field's horizontal direction as north and learns norm and dip */
static void mekf_init(fw_filter *f, const sd_proto_config *c)
{
    sd_real m[3];
    uint8_t i;
    /* the defaults straight into the filter (no 116-byte copy on the stack) */
    sd_mekf_default_params(&f->mekf.par);
    for (i = 0; i < 3; i++)
        m[i] = (sd_real)c->mag_ref[i];
    sd_mekf_init(&f->mekf, &f->mekf.par, m, c->frame ? 1 : -1);
}

static int mekf_step(fw_filter *f, const sd_triad_ref *ref, const sd_real gyr[3],
                     const sd_real acc[3], const sd_real mag[3], sd_real dt, sd_real q[4])
{
    int fl = sd_mekf_step(&f->mekf, gyr, acc, mag, dt);
    (void)ref;
    nan_unless_ok(sd_mekf_get_quat(&f->mekf, q), q); /* its output, not its state */
    return fl;
}
#endif

/* FW_NO_EKF / FW_NO_EKF_RW (e.g. make firmware FW_DEFS=-DFW_NO_EKF_RW) leave a
 * filter out of a flash-tight build, FW_WITH_MEKF puts mekf in (first: the
 * default mode); the HELLO's mode mask tells the PC. */
const fw_mode fw_modes[] = {
#ifdef FW_WITH_MEKF
    {SD_MODE_MEKF, 1, mekf_init, mekf_step},
#endif
#ifndef FW_NO_EKF
    {SD_MODE_EKF, 0, ekf_init, ekf_step},
#endif
#ifndef FW_NO_EKF_RW
    {SD_MODE_EKF_RW, 1, ekf_rw_init, ekf_rw_step},
#endif
};
const uint8_t fw_mode_count = sizeof(fw_modes) / sizeof(fw_modes[0]);

const fw_mode *fw_mode_find(uint8_t id)
{
    uint8_t i;
    for (i = 0; i < fw_mode_count; i++)
        if (fw_modes[i].id == id)
            return &fw_modes[i];
    return 0;
}

uint8_t fw_mode_mask(void)
{
    uint8_t i, m = 1u << SD_MODE_RAW;
    for (i = 0; i < fw_mode_count; i++)
        m |= (uint8_t)(1u << fw_modes[i].id);
    return m;
}
