/* WebAssembly entry points of the C core (every C file of src/ compiled for wasm32 by mk/view.mk),
 * float32 (sd_real = float) with the core's default parameters, as the host's strapdown._core32
 * runs them: the batch filters on arrays the caller placed in the module's memory (sd_wasm_alloc),
 * and one filter stepped sample by sample (the page in raw mode). */
#include <stdlib.h>

#include "sd_batch.h"
#include "sd_mekf.h"

enum { F_TRIAD, F_EKF, F_EKF_RW, F_MEKF };

void *sd_wasm_alloc(size_t n)
{
    return malloc(n);
}
void sd_wasm_free(void *p)
{
    free(p);
}

/* filter: 0 triad, 1 ekf, 2 ekf_rw, 3 mekf; returns 0, or -1 for unusable references */
int sd_wasm_run(int filter, size_t n, const float *t, const float *gyr, const float *acc,
                const float *mag, const float *acc_ref, const float *mag_ref, int method, float *q,
                unsigned char *flags)
{
    sd_triad_ref ref;
    if (sd_triad_ref_init(&ref, acc_ref, mag_ref, (sd_triad_method)method) != 0)
        return -1;
    if (filter == F_TRIAD) {
        sd_batch_triad(&ref, NULL, n, acc, mag, q, flags);
    } else if (filter == F_EKF) {
        sd_ekf_params p;
        sd_ekf f;
        sd_ekf_default_params(&p);
        sd_ekf_init(&f, &p);
        sd_batch_ekf(&f, &ref, 0.0f, n, t, gyr, acc, mag, q, flags);
    } else if (filter == F_EKF_RW) {
        sd_ekf_rw_params p;
        sd_ekf_rw f;
        sd_ekf_rw_default_params(&p);
        sd_ekf_rw_init(&f, &p);
        sd_batch_ekf_rw(&f, &ref, 0.0f, n, t, gyr, acc, mag, q, NULL, flags);
    } else if (filter == F_MEKF) {
        sd_mekf_params p;
        sd_mekf f;
        sd_mekf_default_params(&p);
        if (sd_mekf_init(&f, &p, mag_ref, acc_ref[2] > 0.0f ? 1 : -1) != SD_OK)
            return -1;
        sd_batch_mekf(&f, 0.0f, n, t, gyr, acc, mag, q, NULL, flags);
    } else {
        return -1;
    }
    return 0;
}

/* ---- one filter, step by step: the page's estimate from a board's RAW frames ---------- */
static struct {
    int filter;
    sd_triad_ref ref;
    union {
        sd_ekf ekf;
        sd_ekf_rw ekf_rw;
        sd_mekf mekf;
    } f;
} g_step = {-1};
/* exchange buffer: in gyr[3] acc[3] mag[3] (rad/s, m/s^2, any field unit), out q[4] */
static float g_io[13];

float *sd_wasm_io(void)
{
    return g_io;
}

/* references in the navigation frame (acc_ref: gravity's direction, up or down; mag_ref:
 * the field); filter 1 ekf, 2 ekf_rw, 3 mekf. Returns 0, or -1 (unknown filter, bad refs). */
int sd_wasm_step_init(int filter, float ax, float ay, float az, float mx, float my, float mz)
{
    const float acc_ref[3] = {ax, ay, az}, mag_ref[3] = {mx, my, mz};
    g_step.filter = -1;
    if (filter == F_MEKF) {
        sd_mekf_params p;
        sd_mekf_default_params(&p);
        if (sd_mekf_init(&g_step.f.mekf, &p, mag_ref, az > 0.0f ? 1 : -1) != SD_OK)
            return -1;
    } else if (filter == F_EKF || filter == F_EKF_RW) {
        if (sd_triad_ref_init(&g_step.ref, acc_ref, mag_ref, SD_TRIAD_BALANCED) != 0)
            return -1;
        if (filter == F_EKF) {
            sd_ekf_params p;
            sd_ekf_default_params(&p);
            sd_ekf_init(&g_step.f.ekf, &p);
        } else {
            sd_ekf_rw_params p;
            sd_ekf_rw_default_params(&p);
            sd_ekf_rw_init(&g_step.f.ekf_rw, &p);
        }
    } else {
        return -1;
    }
    g_step.filter = filter;
    return 0;
}

/* one sample from g_io[0..8] over dt (0 at the first sample, as the batch filters do);
 * g_io[9..12] <- q (NaN until initialised). Returns SD_FLAG_* bits, or -1 without init. */
int sd_wasm_step(float dt)
{
    const float *gyr = g_io, *acc = g_io + 3, *mag = g_io + 6;
    float q[4];
    volatile float zero = 0.0f;
    int fl, i, st;
    if (g_step.filter == F_EKF) {
        fl = sd_ekf_step(&g_step.f.ekf, &g_step.ref, gyr, acc, mag, dt);
        st = sd_ekf_get_quat(&g_step.f.ekf, q);
    } else if (g_step.filter == F_EKF_RW) {
        fl = sd_ekf_rw_step(&g_step.f.ekf_rw, &g_step.ref, gyr, acc, mag, dt);
        st = sd_ekf_rw_get_quat(&g_step.f.ekf_rw, q);
    } else if (g_step.filter == F_MEKF) {
        fl = sd_mekf_step(&g_step.f.mekf, gyr, acc, mag, dt);
        st = sd_mekf_get_quat(&g_step.f.mekf, q); /* its output, not its state */
    } else {
        return -1;
    }
    for (i = 0; i < 4; i++)
        g_io[9 + i] = st == SD_OK ? q[i] : zero / zero;
    return fl;
}
