#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"
#include "sd_status.h"

/* Variance floor: keeps P positive when float32 round-off eats a diagonal. */
#define SD_KF_VAR_FLOOR SD_C(1e-12)
/* Variance ceiling of the error quaternion's vector part: |e_v| <= 1, so 1
 * means "attitude unknown". Only reachable without measurements, when the
 * process noise and, in ekf_rw, the bias uncertainty (T^2/4 P_bb over a gap
 * of T seconds) would grow P past anything meaningful. */
#define SD_KF_VAR_MAX SD_C(1.0)

/* On hosts the bodies are inlined with n fixed (4, 7) so loops unroll; on
 * the AVR one copy serves both sizes. Index 0 (radial) is never coupled to
 * the others (prediction and noise leave it alone; with diagonal R its update
 * is separate), so its row and column stay zero off the diagonal. */

/* o = C v, entries from..2: one vector turned by the 3x3 C (row-major). Out
 * of line on the AVR: one copy for the six uses, and less flash. */
SD_AVR_NOINLINE void turn3(const sd_real *SD_RESTRICT C, const sd_real *SD_RESTRICT v,
                           sd_real *SD_RESTRICT o, int from)
{
    int s;
    for (s = from; s < 3; s++)
        o[s] = C[3 * s] * v[0] + C[3 * s + 1] * v[1] + C[3 * s + 2] * v[2];
}

SD_HOT_INLINE void predict_cov(const int n, sd_real *SD_RESTRICT P, const sd_real d[4],
                               const sd_real c, const sd_real *SD_RESTRICT qd)
{
    /* C = R(d)^T, the exact turn of the estimate's frame over the step:
     * (w^2 - |v|^2) I + 2 v v^T - 2 w [v x] for d = [w, v] (unit) */
    const sd_real w = d[0], u0 = SD_C(2.0) * d[1], u1 = SD_C(2.0) * d[2], u2 = SD_C(2.0) * d[3];
    const sd_real xx = u0 * d[1], yy = u1 * d[2], zz = u2 * d[3];
    const sd_real xy = u0 * d[2], xz = u0 * d[3], yz = u1 * d[3];
    const sd_real wx = w * u0, wy = w * u1, wz = w * u2, a = SD_C(1.0) - (xx + yy + zz);
    const sd_real C[9] = {a + xx, xy + wz, xz - wy, xy - wz, a + yy, yz + wx, xz + wy, yz - wx, a + zz};
    sd_real G[3][3], v[3], g[3];
    int r, s, j;
    /* G = C P on the vector rows: each column turned. The vector-bias block
     * is final here (C acts on the attitude rows only). */
    for (j = 1; j < n; j++) {
        v[0] = P[n + j];
        v[1] = P[2 * n + j];
        v[2] = P[3 * n + j];
        turn3(C, v, g, 0);
        for (r = 0; r < 3; r++) {
            if (j < 4) {
                G[r][j - 1] = g[r];
            } else {
                P[(1 + r) * n + j] = g[r];
                P[j * n + 1 + r] = g[r];
            }
        }
    }
    /* vector block: G C^T (rows of G turned), upper triangle mirrored */
    for (r = 0; r < 3; r++) {
        turn3(C, G[r], g, r);
        for (s = r; s < 3; s++) {
            P[(1 + r) * n + 1 + s] = g[s];
            P[(1 + s) * n + 1 + r] = g[s];
        }
    }
    if (n == 7) {
        /* then [I -cI; 0 I] on (vector, bias): Pvb' = Pvb - c Pbb,
         * Pvv -= c (Pvb' + Pvb'^T) + c^2 Pbb */
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++) {
                sd_real v = P[(1 + r) * n + 4 + s] - c * P[(4 + r) * n + 4 + s];
                P[(1 + r) * n + 4 + s] = v;
                P[(4 + s) * n + 1 + r] = v;
            }
        for (r = 0; r < 3; r++)
            for (s = r; s < 3; s++) {
                sd_real v = P[(1 + r) * n + 1 + s] -
                            c * (P[(1 + r) * n + 4 + s] + P[(1 + s) * n + 4 + r] +
                                 c * P[(4 + r) * n + 4 + s]);
                P[(1 + r) * n + 1 + s] = v;
                P[(1 + s) * n + 1 + r] = v;
            }
    }
    for (j = 1; j < n; j++)
        P[j * n + j] += qd[j - 1];
}

void sd_kf_predict_cov(int n, sd_real *P, const sd_real d[4], sd_real c, const sd_real *qd)
{
    if (n == 4)
        predict_cov(4, P, d, c, qd);
    else if (n == 7)
        predict_cov(7, P, d, c, qd);
}

SD_HOT_INLINE void floor_var(sd_real *v)
{
    if (*v < SD_KF_VAR_FLOOR)
        *v = SD_KF_VAR_FLOOR;
}

SD_HOT_INLINE int quat_update(const int n, sd_real *SD_RESTRICT x, sd_real *SD_RESTRICT P,
                              const sd_real *SD_RESTRICT z, const sd_real *SD_RESTRICT r)
{
    /* D: the correction, [1, vector, bias] (its head is the quaternion
     * [1, D] the estimate is multiplied by); Pc: row c of P */
    sd_real D[SD_KF_MAX_N], Pc[SD_KF_MAX_N - 1], k0;
    int c, i, j, neg;
    /* the measured quaternion on the prediction's hemisphere */
    neg = x[0] * z[0] + x[1] * z[1] + x[2] * z[2] + x[3] * z[3] < SD_C(0.0);
    /* radial component: a scalar filter of its own. Its correction only
     * rescales q, which the renormalisation undoes (to third order in the
     * correction, < 1e-8 rad), so only its variance is updated. */
    k0 = P[0] / (P[0] + r[0]);
    P[0] -= k0 * P[0];
    floor_var(&P[0]);
    /* vector part (and bias): three scalar updates, innovation y_c - D_c,
     * on the upper triangle only (mirrored once at the end) */
    D[0] = SD_C(1.0);
    for (j = 1; j < n; j++)
        D[j] = SD_C(0.0);
    for (c = 1; c < 4; c++) {
        /* y_c: component c of the measured error quaternion q^* (x) z */
        const int a = c == 3 ? 1 : c + 1, b = a == 3 ? 1 : a + 1;
        sd_real v = x[0] * z[c] - z[0] * x[c] - (x[a] * z[b] - x[b] * z[a]);
        const sd_real inv = SD_C(1.0) / (P[c * n + c] + r[c]);
        v = (neg ? -v : v) - D[c];
        for (j = 1; j < n; j++)
            Pc[j - 1] = j < c ? P[j * n + c] : P[c * n + j];
        for (i = 1; i < n; i++) {
            /* row i from the diagonal on, by walking pointers and a byte
             * count: few live values across the float calls on the AVR */
            sd_real *SD_RESTRICT pi = P + i * n + i;
            const sd_real *SD_RESTRICT pc = Pc + i - 1;
            const sd_real ki = *pc * inv;
            unsigned char m = (unsigned char)(n - i);
            D[i] += ki * v;
            do {
                *pi -= ki * *pc++;
                pi++;
            } while (--m);
        }
    }
    for (i = 1; i < n; i++) {
        floor_var(&P[i * n + i]);
        for (j = i + 1; j < n; j++)
            P[j * n + i] = P[i * n + j];
    }
    /* q <- q (x) [1, D], renormalised; the bias additively */
    sd_quat_mul(x, D, x);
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
    /* T = blockdiag(L(q), I): L(q) v = q (x) v, L(q) = [q, Xi(q)] */
    sd_real T[SD_KF_MAX_N * SD_KF_MAX_N], TP[SD_KF_MAX_N * SD_KF_MAX_N], Xi[12];
    int i, j, m;
    if (n != 4 && n != 7)
        return;
    for (i = 0; i < n * n; i++)
        T[i] = SD_C(0.0);
    sd_kin_xi(x, Xi);
    for (i = 0; i < 4; i++) {
        T[i * n] = x[i];
        for (j = 1; j < 4; j++)
            T[i * n + j] = Xi[i * 3 + j - 1];
    }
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

/* Attitude unknown about an axis (its variance past the ceiling): that row
 * and column are scaled so the variance sits at the ceiling (a congruence
 * with a diagonal matrix: symmetric, positive, correlations kept), or, for a
 * variance that is not finite (dt ~ 1e30), replaced by the ceiling alone. The
 * attitude's correlation with the bias is then dropped (a block-diagonal part
 * of a positive matrix is positive), so the measurements after an outage
 * bring the attitude back without kicking the bias; with every axis at the
 * ceiling, sd_kf_step restarts the attitude from the measurement (one
 * correction q (x) [1, D] turns at most 90 degrees). */
static void cap_cov(int n, sd_real *P)
{
    sd_real s[3];
    int i, j, capped = 0;
    for (i = 0; i < 3; i++) {
        const sd_real v = P[(1 + i) * n + 1 + i];
        s[i] = SD_C(1.0);
        if (!(v <= SD_KF_VAR_MAX)) {
            s[i] = SD_FINITE(v) ? SD_SQRT(SD_KF_VAR_MAX / v) : SD_C(0.0);
            capped = 1;
        }
    }
    if (!capped)
        return;
    for (i = 1; i < 4; i++) {
        for (j = 1; j < 4; j++)
            P[i * n + j] *= s[i - 1] * s[j - 1];
        if (s[i - 1] == SD_C(0.0)) /* its row is now 0 (inf * 0 on the diagonal) */
            P[i * n + i] = SD_KF_VAR_MAX;
        for (j = 4; j < n; j++)
            P[i * n + j] = P[j * n + i] = SD_C(0.0);
    }
}

int sd_kf_predict(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real gyr[3],
                  sd_real dt, int alone)
{
    sd_real th[3], qd[SD_KF_MAX_N - 1], d[4];
    int i;
    for (i = 0; i < 3; i++)
        th[i] = (n == 7 ? gyr[i] - x[4 + i] : gyr[i]) * dt;
    for (i = 0; i < n - 1; i++)
        qd[i] = qd_rate[i] * dt;
    sd_kin_delta(th, d);
    if (!SD_FINITE(d[0])) /* |w dt| overflowed: finite but absurd input */
        return SD_FLAG_BAD_GYRO;
    /* the bias error turns the attitude by -dt/2 (the paper's -Xi(q)/2) */
    sd_kf_predict_cov(n, P, d, SD_C(0.5) * dt, qd);
    sd_quat_mul(x, d, x);
    if (alone) { /* no update follows: renormalise here, and bound P */
        sd_quat_normalize(x);
        cap_cov(n, P);
    }
    return 0;
}

int sd_kf_step(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real *r,
               const sd_real *z, const sd_real gyr[3], sd_real dt)
{
    int flags = sd_kf_input_flags(gyr, dt);
    if (!flags)
        flags = sd_kf_predict(n, x, P, qd_rate, gyr, dt, !z || !r);
    if (!z) {
        flags |= SD_FLAG_NO_MEAS;
    } else if (!r) {
        flags |= SD_FLAG_REJECTED;
    } else {
        /* attitude unknown about every axis (after a long outage, see
         * cap_cov; half the ceiling, clear of its round-off): start again
         * from the measurement, bias and P kept */
        const sd_real unknown = SD_C(0.5) * SD_KF_VAR_MAX;
        if (P[n + 1] >= unknown && P[2 * n + 2] >= unknown && P[3 * n + 3] >= unknown) {
            int i;
            for (i = 0; i < 4; i++)
                x[i] = z[i];
        }
        sd_kf_quat_update(n, x, P, z, r);
    }
    return flags;
}
