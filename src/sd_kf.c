#include "sd_kf.h"
#include "sd_quat.h"
#include "sd_status.h"

/* Variance floor: keeps P positive when float32 round-off eats a diagonal. */
#define SD_KF_VAR_FLOOR SD_C(1e-12)

/* The bodies are inlined with n fixed (4, 7) so loops unroll and the
 * n = 4 build carries no bias code. Index 0 (radial) is never coupled to the
 * others (prediction and noise leave it alone; with diagonal R its update is
 * separate), so its row and column stay zero off the diagonal. */
SD_HOT_INLINE void predict_cov(const int n, sd_real *SD_RESTRICT P, const sd_real th[3],
                               const sd_real c, const sd_real *SD_RESTRICT qd)
{
    const sd_real t1 = th[0], t2 = th[1], t3 = th[2];
    sd_real G[3][SD_KF_MAX_N];
    int r, j;
    /* G = A P on the vector rows, A = I - [th x]: each column minus th x it */
    for (j = 1; j < n; j++) {
        const sd_real v1 = P[n + j], v2 = P[2 * n + j], v3 = P[3 * n + j];
        G[0][j] = v1 - (t2 * v3 - t3 * v2);
        G[1][j] = v2 - (t3 * v1 - t1 * v3);
        G[2][j] = v3 - (t1 * v2 - t2 * v1);
    }
    /* vector block: G A^T, upper triangle mirrored; vector-bias block: G */
    for (r = 0; r < 3; r++) {
        const sd_real g1 = G[r][1], g2 = G[r][2], g3 = G[r][3];
        sd_real a;
        /* entries s >= r of g - th x g */
        switch (r) {
        case 0:
            a = g1 - (t2 * g3 - t3 * g2);
            P[n + 1] = a;
            /* fall through */
        case 1:
            a = g2 - (t3 * g1 - t1 * g3);
            P[(1 + r) * n + 2] = a;
            P[2 * n + 1 + r] = a;
            /* fall through */
        default:
            a = g3 - (t1 * g2 - t2 * g1);
            P[(1 + r) * n + 3] = a;
            P[3 * n + 1 + r] = a;
        }
        for (j = 4; j < n; j++) {
            P[(1 + r) * n + j] = G[r][j];
            P[j * n + 1 + r] = G[r][j];
        }
    }
    if (n == 7) {
        /* then [I -cI; 0 I] on (vector, bias): Pvb -= c Pbb,
         * Pvv -= c (Pvb' + Pvb'^T) + c^2 Pbb */
        sd_real B[3][3];
        int s;
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++) {
                B[r][s] = P[(1 + r) * n + 4 + s] - c * P[(4 + r) * n + 4 + s];
                P[(1 + r) * n + 4 + s] = B[r][s];
                P[(4 + s) * n + 1 + r] = B[r][s];
            }
        for (r = 0; r < 3; r++)
            for (s = r; s < 3; s++) {
                sd_real v = P[(1 + r) * n + 1 + s] -
                            c * (B[r][s] + B[s][r] + c * P[(4 + r) * n + 4 + s]);
                P[(1 + r) * n + 1 + s] = v;
                P[(1 + s) * n + 1 + r] = v;
            }
    }
    for (j = 1; j < n; j++)
        P[j * n + j] += qd[j - 1];
}

void sd_kf_predict_cov(int n, sd_real *P, const sd_real th[3], sd_real c, const sd_real *qd)
{
    if (n == 4)
        predict_cov(4, P, th, c, qd);
    else if (n == 7)
        predict_cov(7, P, th, c, qd);
}

SD_HOT_INLINE void floor_var(sd_real *v)
{
    if (*v < SD_KF_VAR_FLOOR)
        *v = SD_KF_VAR_FLOOR;
}

SD_HOT_INLINE int quat_update(const int n, sd_real *SD_RESTRICT x, sd_real *SD_RESTRICT P,
                              const sd_real *SD_RESTRICT z, const sd_real *SD_RESTRICT r)
{
    sd_real zz[4], y[4], e[4], D[SD_KF_MAX_N], Pc[SD_KF_MAX_N], k[SD_KF_MAX_N], d, k0;
    int c, i, j;
    /* the measured quaternion on the prediction's hemisphere */
    d = x[0] * z[0] + x[1] * z[1] + x[2] * z[2] + x[3] * z[3];
    if (d < SD_C(0.0))
        for (c = 0; c < 4; c++)
            zz[c] = -z[c];
    else
        for (c = 0; c < 4; c++)
            zz[c] = z[c];
    /* vector part of the measured error quaternion y = q^* (x) z (its scalar,
     * |q . z|, is the radial component) */
    y[1] = x[0] * zz[1] - zz[0] * x[1] - (x[2] * zz[3] - x[3] * zz[2]);
    y[2] = x[0] * zz[2] - zz[0] * x[2] - (x[3] * zz[1] - x[1] * zz[3]);
    y[3] = x[0] * zz[3] - zz[0] * x[3] - (x[1] * zz[2] - x[2] * zz[1]);
    /* radial component: a scalar filter of its own. Its correction only
     * rescales q, which the renormalisation undoes (to third order in the
     * correction, < 1e-8 rad), so only its variance is updated. */
    k0 = P[0] / (P[0] + r[0]);
    P[0] -= k0 * P[0];
    floor_var(&P[0]);
    /* vector part (and bias): three scalar updates, innovation y_c - D_c,
     * on the upper triangle only (mirrored once at the end) */
    for (j = 1; j < n; j++)
        D[j] = SD_C(0.0);
    for (c = 1; c < 4; c++) {
        const sd_real inv = SD_C(1.0) / (P[c * n + c] + r[c]);
        const sd_real v = y[c] - D[c];
        for (j = 1; j < n; j++) {
            Pc[j] = j < c ? P[j * n + c] : P[c * n + j];
            k[j] = Pc[j] * inv;
            D[j] += k[j] * v;
        }
        for (i = 1; i < n; i++) {
            sd_real *SD_RESTRICT Pi = P + i * n;
            const sd_real ki = k[i];
            for (j = i; j < n; j++)
                Pi[j] -= ki * Pc[j];
        }
    }
    for (i = 1; i < n; i++) {
        floor_var(&P[i * n + i]);
        for (j = i + 1; j < n; j++)
            P[j * n + i] = P[i * n + j];
    }
    /* q <- q (x) [1, D], renormalised */
    e[0] = SD_C(1.0);
    e[1] = D[1];
    e[2] = D[2];
    e[3] = D[3];
    sd_quat_mul(x, e, x);
    sd_quat_normalize(x);
    for (j = 4; j < n; j++)
        x[j] += D[j];
    return 0;
}

int sd_kf_meas_var_ok(const sd_real r[4])
{
    /* r = inf is allowed: that component is ignored */
    return r[0] > SD_C(0.0) && r[1] > SD_C(0.0) && r[2] > SD_C(0.0) && r[3] > SD_C(0.0);
}

int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4])
{
    if (n == 4)
        return quat_update(4, x, P, z, r);
    if (n == 7)
        return quat_update(7, x, P, z, r);
    return -1;
}

void sd_kf_paper_cov(int n, const sd_real *x, const sd_real *P, sd_real *Pp)
{
    /* T = blockdiag(L(q), I): L(q) v = q (x) v */
    sd_real T[SD_KF_MAX_N * SD_KF_MAX_N], TP[SD_KF_MAX_N * SD_KF_MAX_N];
    const sd_real w = x[0], a = x[1], b = x[2], g = x[3];
    const sd_real L[16] = {w, -a, -b, -g, a, w, -g, b, b, g, w, -a, g, -b, a, w};
    int i, j, m;
    if (n != 4 && n != 7)
        return;
    for (i = 0; i < n * n; i++)
        T[i] = SD_C(0.0);
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++)
            T[i * n + j] = L[i * 4 + j];
    for (i = 4; i < n; i++)
        T[i * n + i] = SD_C(1.0);
    for (i = 0; i < n; i++)
        for (j = 0; j < n; j++) {
            sd_real s = SD_C(0.0);
            for (m = 0; m < n; m++)
                s += T[i * n + m] * P[m * n + j];
            TP[i * n + j] = s;
        }
    for (i = 0; i < n; i++)
        for (j = i; j < n; j++) { /* upper triangle, mirrored: exactly symmetric */
            sd_real s = SD_C(0.0);
            for (m = 0; m < n; m++)
                s += TP[i * n + m] * T[j * n + m];
            Pp[i * n + j] = s;
            Pp[j * n + i] = s;
        }
}

int sd_kf_input_flags(const sd_real gyr[3], sd_real dt)
{
    if (!(SD_FINITE(gyr[0]) && SD_FINITE(gyr[1]) && SD_FINITE(gyr[2])))
        return SD_FLAG_BAD_GYRO;
    if (!(dt > SD_C(0.0)) || !SD_FINITE(dt))
        return SD_FLAG_BAD_DT;
    return 0;
}
