#include "sd_batch.h"
#include "sd_kf.h"
#include "sd_quat.h"

static void put_nan(sd_real *q, int k)
{
    /* 0/0 without <math.h> NAN, which avr-libc lacks in some versions */
    volatile sd_real zero = SD_C(0.0);
    int i;
    for (i = 0; i < k; i++)
        q[i] = zero / zero;
}

static void put(sd_real *dst, const sd_real *src, int k)
{
    int i;
    for (i = 0; i < k; i++)
        dst[i] = src[i];
}

static sd_real step_dt(const sd_real *t, size_t k, sd_real dt0)
{
    return k == 0 ? dt0 : t[k] - t[k - 1];
}

static const sd_real *row(const sd_real *v, size_t k)
{
    return v ? v + 3 * k : 0;
}

void sd_batch_triad(const sd_triad_ref *ref, const sd_real *last0, size_t n, const sd_real *acc,
                    const sd_real *mag, sd_real *q, unsigned char *flags)
{
    sd_real last[4] = {0, 0, 0, 0};
    int have = last0 != 0;
    size_t k;
    if (have)
        put(last, last0, 4);
    for (k = 0; k < n; k++) {
        sd_real z[4];
        unsigned char fl = 0;
        if (mag && sd_triad(ref, acc + 3 * k, mag + 3 * k, z) == SD_OK) {
            put(last, z, 4);
            have = 1;
        } else if (sd_triad_tilt(ref, acc + 3 * k, have ? last : 0, z) == SD_OK) {
            put(last, z, 4);
            have = 1;
            fl = SD_FLAG_NO_MAG;
        } else {
            fl = SD_FLAG_NO_MEAS;
        }
        if (have)
            put(q + 4 * k, last, 4);
        else {
            put_nan(q + 4 * k, 4);
            fl |= SD_FLAG_NOT_INIT;
        }
        flags[k] = fl;
    }
}

void sd_batch_gyro(const sd_triad_ref *ref, const sd_real *q0, sd_real dt0, size_t n,
                   const sd_real *t, const sd_real *gyr, const sd_real *acc, const sd_real *mag,
                   sd_real *q, unsigned char *flags)
{
    sd_gyro g;
    size_t k;
    sd_gyro_init(&g);
    if (q0 && dt0 == SD_C(0.0))
        sd_gyro_set(&g, q0);
    else if (q0) {
        /* the previous call's state as it was: normalising it again would
         * change its last bits */
        put(g.q, q0, 4);
        g.initialized = 1;
    }
    for (k = 0; k < n; k++) {
        const sd_real *w = gyr + 3 * k;
        sd_real dt = step_dt(t, k, dt0);
        unsigned char fl = 0;
        if (!g.initialized) {
            sd_real z[4];
            if (mag ? sd_triad(ref, acc + 3 * k, mag + 3 * k, z) == SD_OK
                    : sd_triad_tilt(ref, acc + 3 * k, 0, z) == SD_OK) {
                sd_gyro_set(&g, z);
                fl = mag ? 0 : SD_FLAG_NO_MAG;
            }
        } else if (k == 0 && dt0 == SD_C(0.0)) {
            /* the initial condition holds at the first sample: nothing to integrate */
        } else if (!(SD_FINITE(w[0]) && SD_FINITE(w[1]) && SD_FINITE(w[2]))) {
            fl |= SD_FLAG_BAD_GYRO;
        } else if (!(dt > SD_C(0.0)) || !SD_FINITE(dt)) {
            fl |= SD_FLAG_BAD_DT;
        } else {
            sd_kin_step(g.q, w, dt);
        }
        if (g.initialized)
            put(q + 4 * k, g.q, 4);
        else {
            put_nan(q + 4 * k, 4);
            fl |= SD_FLAG_NOT_INIT;
        }
        flags[k] = fl;
    }
}

/* the one loop of both EKFs (sd_kf.h): n_x = 4 or 7 */
static void batch_kf(int n_x, sd_real *x, sd_real *P, const sd_kf_model *m, int *initialized,
                     const sd_triad_ref *ref, sd_real dt0, size_t n, const sd_real *t,
                     const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                     sd_real *bias, unsigned char *flags)
{
    size_t k;
    for (k = 0; k < n; k++) {
        flags[k] = (unsigned char)sd_kf_step(n_x, x, P, m, initialized, ref, gyr + 3 * k,
                                             acc + 3 * k, row(mag, k), step_dt(t, k, dt0));
        if (*initialized) {
            put(q + 4 * k, x, 4);
            if (bias)
                put(bias + 3 * k, x + 4, 3);
        } else {
            put_nan(q + 4 * k, 4);
            if (bias)
                put_nan(bias + 3 * k, 3);
        }
    }
}

void sd_batch_ekf(sd_ekf *f, const sd_triad_ref *ref, sd_real dt0, size_t n, const sd_real *t,
                  const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                  unsigned char *flags)
{
    batch_kf(4, f->q, f->P, &f->m, &f->initialized, ref, dt0, n, t, gyr, acc, mag, q, 0, flags);
}

void sd_batch_ekf_rw(sd_ekf_rw *f, const sd_triad_ref *ref, sd_real dt0, size_t n, const sd_real *t,
                     const sd_real *gyr, const sd_real *acc, const sd_real *mag, sd_real *q,
                     sd_real *bias, unsigned char *flags)
{
    batch_kf(7, f->x, f->P, &f->m, &f->initialized, ref, dt0, n, t, gyr, acc, mag, q, bias, flags);
}

void sd_batch_mekf(sd_mekf *f, sd_real dt0, size_t n, const sd_real *t, const sd_real *gyr,
                   const sd_real *acc, const sd_real *mag, sd_real *q, sd_real *bias,
                   unsigned char *flags)
{
    size_t k;
    for (k = 0; k < n; k++) {
        flags[k] = (unsigned char)sd_mekf_step(f, gyr + 3 * k, acc + 3 * k, mag + 3 * k,
                                               step_dt(t, k, dt0));
        if (sd_mekf_get_quat(f, q + 4 * k) != SD_OK)
            put_nan(q + 4 * k, 4);
        if (bias && sd_mekf_get_bias(f, bias + 3 * k) != SD_OK)
            put_nan(bias + 3 * k, 3);
    }
}
