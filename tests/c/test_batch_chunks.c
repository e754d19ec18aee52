/* A log processed in chunks (the state carried between batch calls, dt0 the
 * step into each chunk) gives exactly, bit for bit, the outputs of one call
 * over all samples: every batch filter, split anywhere (before the first
 * estimate, at a zero time step, at a NaN row, one sample per call).
 * Mutants tried: dt0 ignored (0 passed on) and the held TRIAD attitude not
 * carried (NULL) each fail here. */
#include <string.h>

#include "check.h"
#include "sd_batch.h"
#include "sd_mekf.h"
#include "sd_quat.h"

enum { N = 300, F_TRIAD, F_TRIAD6, F_GYRO, F_EKF, F_EKF_RW, F_MEKF };

static sd_real t[N], gyr[3 * N], acc[3 * N], mag[3 * N];
static sd_triad_ref ref;

/* a turning, wobbling sensor at 100 Hz: gravity and field seen in the body */
static void make_log(void)
{
    const sd_real acc_ref[3] = {0, 0, -1}, mag_ref[3] = {20, 0, 45};
    const sd_real g_nav[3] = {0, 0, SD_C(-9.81)};
    sd_real q[4] = {1, 0, 0, 0};
    volatile sd_real zero = 0;
    int k, i;
    CHECK_EQ_INT(sd_triad_ref_init(&ref, acc_ref, mag_ref, SD_TRIAD_BALANCED), SD_OK);
    for (k = 0; k < N; k++) {
        sd_real qc[4], w[3];
        t[k] = SD_C(0.01) * (sd_real)k;
        w[0] = SD_C(0.4) * (sd_real)sin(0.05 * k);
        w[1] = SD_C(0.3) * (sd_real)cos(0.03 * k);
        w[2] = SD_C(0.5);
        if (k)
            sd_kin_step(q, w, SD_C(0.01));
        sd_quat_conj(q, qc);
        sd_quat_rotate(qc, g_nav, acc + 3 * k);
        sd_quat_rotate(qc, mag_ref, mag + 3 * k);
        for (i = 0; i < 3; i++) {
            gyr[3 * k + i] = w[i] + SD_C(0.01) * (sd_real)(check_uniform() - 0.5);
            acc[3 * k + i] += SD_C(0.2) * (sd_real)(check_uniform() - 0.5);
            mag[3 * k + i] += SD_C(0.5) * (sd_real)(check_uniform() - 0.5);
        }
    }
    for (k = 0; k < 5; k++) /* no estimate before sample 5 */
        acc[3 * k] = zero / zero;
    t[120] = t[119];            /* a zero time step, at a chunk edge below */
    gyr[3 * 150] = zero / zero; /* a NaN gyro row, at a chunk edge below */
    mag[3 * 200 + 1] = zero / zero;
}

typedef struct {
    sd_ekf ekf;
    sd_ekf_rw rw;
    sd_mekf mekf;
    sd_real last[4]; /* the previous chunk's last estimate (TRIAD, gyro) */
    int have;
} state;

static void start(state *s)
{
    sd_ekf_params p;
    sd_mekf_params mp;
    const sd_real mag_ref[3] = {20, 0, 45};
    sd_ekf_default_params(&p);
    CHECK_EQ_INT(sd_ekf_init(&s->ekf, &p), SD_OK);
    CHECK_EQ_INT(sd_ekf_rw_init(&s->rw, &p), SD_OK);
    sd_mekf_default_params(&mp);
    CHECK_EQ_INT(sd_mekf_init(&s->mekf, &mp, mag_ref, -1), SD_OK);
    s->have = 0;
}

/* samples [a, b) of the log as one call continuing the previous ones */
static void run(int f, state *s, size_t a, size_t b, sd_real *q, sd_real *bias, unsigned char *fl)
{
    size_t n = b - a;
    sd_real dt0 = a == 0 ? SD_C(0.0) : t[a] - t[a - 1];
    const sd_real *ta = t + a, *w = gyr + 3 * a, *ac = acc + 3 * a, *m = mag + 3 * a;
    q += 4 * a, bias += 3 * a, fl += a;
    if (f == F_TRIAD || f == F_TRIAD6)
        sd_batch_triad(&ref, s->have ? s->last : NULL, n, ac, f == F_TRIAD ? m : NULL, q, fl);
    else if (f == F_GYRO)
        sd_batch_gyro(&ref, s->have ? s->last : NULL,
                      a > 0 && dt0 == SD_C(0.0) ? SD_BATCH_BAD_DT0 : dt0, n, ta, w, ac, m, q, fl);
    else if (f == F_EKF)
        sd_batch_ekf(&s->ekf, &ref, dt0, n, ta, w, ac, m, q, fl);
    else if (f == F_EKF_RW)
        sd_batch_ekf_rw(&s->rw, &ref, dt0, n, ta, w, ac, m, q, bias, fl);
    else
        sd_batch_mekf(&s->mekf, dt0, n, ta, w, ac, m, q, bias, fl);
    s->have = q[4 * (n - 1)] == q[4 * (n - 1)]; /* not NaN: an estimate to carry */
    if (s->have)
        memcpy(s->last, q + 4 * (n - 1), sizeof s->last);
}

static void check_split(int f, const size_t *edges, int n_edges)
{
    static sd_real q1[4 * N], q2[4 * N], b1[3 * N], b2[3 * N];
    static unsigned char f1[N], f2[N];
    state s;
    int i;
    memset(b1, 0, sizeof b1);
    memset(b2, 0, sizeof b2);
    start(&s);
    run(f, &s, 0, N, q1, b1, f1);
    start(&s);
    for (i = 0; i <= n_edges; i++)
        run(f, &s, i ? edges[i - 1] : 0, i < n_edges ? edges[i] : N, q2, b2, f2);
    CHECK(memcmp(q1, q2, sizeof q1) == 0);
    CHECK(memcmp(b1, b2, sizeof b1) == 0);
    CHECK(memcmp(f1, f2, sizeof f1) == 0);
    if (memcmp(q1, q2, sizeof q1) || memcmp(f1, f2, sizeof f1))
        fprintf(stderr, "  filter %d, %d edges\n", f, n_edges);
}

int main(void)
{
    static size_t every[N - 1];
    const size_t edges[] = {1, 3, 5, 6, 77, 120, 150, 151, 299};
    int f, k;
    make_log();
    for (k = 0; k < N - 1; k++)
        every[k] = (size_t)k + 1;
    for (f = F_TRIAD; f <= F_MEKF; f++) {
        check_split(f, edges, (int)(sizeof edges / sizeof edges[0]));
        check_split(f, every, N - 1);
    }
    return check_done("test_batch_chunks");
}
