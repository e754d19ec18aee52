#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"
#include "sd_status.h"

/* Variance floor: keeps P positive when float32 round-off eats a diagonal. */
#define SD_KF_VAR_FLOOR SD_C(1e-12)
/* Variance ceiling of the error quaternion's vector part: |e_v| <= 1, so 1
 * means "attitude unknown". Reached without measurements, about an axis
 * whose r is inf (ignored), or from p0 > 1, when the process noise and, in
 * ekf_rw, the bias uncertainty (T^2/4 P_bb over a gap of T seconds) would
 * grow P past anything meaningful. */
#define SD_KF_VAR_MAX SD_C(1.0)
/* Variance ceiling of a bias state, (rad/s)^2: a gyro "bias" whose standard
 * deviation passes 1 rad/s (57 deg/s) is unknown. Reached from p0_bias > 1
 * (brought to 1 at the first prediction), after a gap longer than 1 / K^2
 * (months at the paper's K) or an absurd dt, whose bias uncertainty would
 * otherwise keep the attitude unknown for good through the coupling. */
#define SD_KF_BIAS_VAR_MAX SD_C(1.0)

/* On hosts the bodies are inlined with n fixed (4, 7) so loops unroll; on
 * the AVR one copy serves both sizes. Index 0 (radial) is never coupled to
 * the others (prediction and noise leave it alone; with diagonal R its update
 * is separate), so its row and column stay zero off the diagonal. */

/* a[0] b[0] + a[1] b[sb] + a[2] b[2 sb]. Out of line on the AVR: one copy
 * for the bias coupling's 21 dot products, and less flash. */
SD_AVR_NOINLINE sd_real dot3(const sd_real *SD_RESTRICT a, const sd_real *SD_RESTRICT b, int sb)
{
    return a[0] * b[0] + a[1] * b[sb] + a[2] * b[2 * sb];
}

/* p[j] -= k x[j] for j < m (m >= 1): a row of the update's rank-one
 * downdate from the diagonal on. Out of line on the AVR: few live values
 * across the float calls, so the pointers stay in registers. */
SD_AVR_NOINLINE void row_sub(sd_real *SD_RESTRICT p, const sd_real *SD_RESTRICT x, sd_real k,
                             unsigned char m)
{
    do
        *p++ -= k * *x++;
    while (--m);
}

/* P[i][j] = P[j][i] for j > i, i, j >= 1: the lower triangle from the upper */
static void mirror(const int n, sd_real *P)
{
    int i, j;
    for (i = 1; i < n; i++)
        for (j = i + 1; j < n; j++)
            P[j * n + i] = P[i * n + j];
}

/* Covariance prediction over one step, n = 4 (quaternion) or 7 (+ bias):
 * P <- F P F^T + diag(0, R diag(qd_v) R^T, diag(qd_b)), F = [1 0 0; 0 I -c R;
 * 0 0 I], R = R(q) for q the estimate before the step (the paper's G(q_k);
 * the body axes in the navigation frame): the attitude block is not turned
 * (the error lives in the navigation frame), the body-frame gyro noise qd_v
 * is rotated into it, and a bias error turns the attitude by -c R (c = dt /
 * 2; ignored when n = 4). qd: n - 1 variance increments (the vector part's
 * per body axis, then the bias). Upper triangle only: the lower one is left
 * stale for the update, or sd_kf_predict when alone, to mirror. */
SD_HOT_INLINE void predict_cov(const int n, sd_real *SD_RESTRICT P, const sd_real q[4],
                               const sd_real c, const sd_real *SD_RESTRICT qd)
{
    /* R = R(q) of the prior estimate (row-major, v_nav = R v_body): the body
     * axes in the navigation frame, where the attitude error lives */
    const sd_real w = q[0], x2 = SD_C(2.0) * q[1], y2 = SD_C(2.0) * q[2], z2 = SD_C(2.0) * q[3];
    const sd_real xx = x2 * q[1], yy = y2 * q[2], zz = z2 * q[3];
    const sd_real xy = x2 * q[2], xz = x2 * q[3], yz = y2 * q[3];
    const sd_real wx = w * x2, wy = w * y2, wz = w * z2;
    /* its last column only for the bias coupling: the noise below needs two */
    sd_real R[9] = {SD_C(1.0) - yy - zz, xy - wz, SD_C(0.0),
                    xy + wz, SD_C(1.0) - xx - zz, SD_C(0.0),
                    xz - wy, yz + wx, SD_C(0.0)};
    /* the body-frame gyro noise diag(qd) seen in the navigation frame,
     * R diag(qd) R^T = qd_z I + sum over k = x, y of (qd_k - qd_z) r_k r_k^T
     * (r_k the columns of R): one third fewer products than the full sum */
    const sd_real d0 = qd[0] - qd[2], d1 = qd[1] - qd[2];
    int r, s;
    if (n == 7) {
        /* a bias error (body frame) turns the attitude by -dt/2 R b:
         * F = [I -c R; 0 I] on (vector, bias). With Pvb' = Pvb - c R Pbb,
         * Pvv' = Pvv - c (R Pvb^T + Pvb' R^T). c multiplies last, so that
         * an absurd dt mostly overflows to infinities of one sign; cap_cov
         * resets any variance that is not a number.
         * Pbb is symmetric in full (only its diagonal changes here). */
        sd_real X[9];
        R[2] = xz + wy;
        R[5] = yz - wx;
        R[8] = SD_C(1.0) - xx - yy;
        for (r = 0; r < 3; r++)
            for (s = 0; s < 3; s++) {
                sd_real *pvb = P + (1 + r) * n + 4 + s;
                X[3 * r + s] = *pvb; /* Pvb, before */
                *pvb -= c * dot3(R + 3 * r, P + 4 * n + 4 + s, n);
            }
        for (r = 0; r < 3; r++)
            for (s = r; s < 3; s++)
                P[(1 + r) * n + 1 + s] -=
                    c * (dot3(R + 3 * r, X + 3 * s, 1) + dot3(P + (1 + r) * n + 4, R + 3 * s, 1));
        for (r = 4; r < 7; r++)
            P[r * n + r] += qd[r - 1];
    }
    for (r = 0; r < 3; r++) {
        /* row r from the diagonal on, walking pointers: few live values
         * across the float calls on the AVR */
        sd_real *SD_RESTRICT p = P + (1 + r) * n + 1 + r;
        const sd_real *rs = R + 3 * r, a0 = d0 * rs[0], a1 = d1 * rs[1];
        unsigned char m = (unsigned char)(3 - r);
        *p += qd[2];
        do {
            *p++ += a0 * rs[0] + a1 * rs[1];
            rs += 3;
        } while (--m);
    }
}

static void predict_cov_n(int n, sd_real *P, const sd_real q[4], sd_real c, const sd_real *qd)
{
    if (n == 4)
        predict_cov(4, P, q, c, qd);
    else
        predict_cov(7, P, q, c, qd);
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
    sd_real D[SD_KF_MAX_N], Pc[SD_KF_MAX_N - 1], e[4], k0;
    int c, i, j;
    /* the measured error quaternion z (x) q^*, with z put on the
     * prediction's hemisphere (its scalar part is z . q) */
    sd_quat_conj(x, e);
    sd_quat_mul(z, e, e);
    if (e[0] < SD_C(0.0))
        for (j = 1; j < 4; j++)
            e[j] = -e[j];
    /* radial component: a scalar filter of its own. Its correction only
     * rescales q, which the renormalisation undoes (to third order in the
     * correction, < 1e-8 rad), so only its variance is updated. */
    k0 = P[0] / (P[0] + r[0]);
    P[0] -= k0 * P[0];
    floor_var(&P[0]);
    /* vector part (and bias): three scalar updates, innovation e_c - D_c,
     * on the upper triangle only (mirrored once at the end) */
    D[0] = SD_C(1.0);
    for (j = 1; j < n; j++)
        D[j] = SD_C(0.0);
    for (c = 1; c < 4; c++) {
        const sd_real inv = SD_C(1.0) / (P[c * n + c] + r[c]);
        const sd_real v = e[c] - D[c];
        for (j = 1; j < n; j++)
            Pc[j - 1] = j < c ? P[j * n + c] : P[c * n + j];
        /* D += K v, K = Pc / (P_cc + r_c); P -= K Pc^T */
        row_sub(D + 1, Pc, -(v * inv), (unsigned char)(n - 1));
        for (i = 1; i < n; i++)
            row_sub(P + i * n + i, Pc + i - 1, Pc[i - 1] * inv, (unsigned char)(n - i));
    }
    for (i = 1; i < n; i++)
        floor_var(&P[i * n + i]);
    mirror(n, P);
    /* q <- [1, D] (x) q, renormalised; the bias additively */
    sd_quat_mul(D, x, x);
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
    /* T = blockdiag(Q(q), I): Q(q) e = e (x) q, column j = e_j (x) q */
    sd_real T[SD_KF_MAX_N * SD_KF_MAX_N], TP[SD_KF_MAX_N * SD_KF_MAX_N], e[4], col[4];
    int i, j, m;
    if (n != 4 && n != 7)
        return;
    for (i = 0; i < n * n; i++)
        T[i] = SD_C(0.0);
    for (j = 0; j < 4; j++) {
        for (i = 0; i < 4; i++)
            e[i] = i == j ? SD_C(1.0) : SD_C(0.0);
        sd_quat_mul(e, x, col);
        for (i = 0; i < 4; i++)
            T[i * n + j] = col[i];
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

/* Bounds on the variances after a prediction: an attitude variance past
 * SD_KF_VAR_MAX ("unknown about that axis") or a bias variance past
 * SD_KF_BIAS_VAR_MAX is brought to its bound. A bias variance by a
 * congruence (its row and column scaled by sqrt(max / v)), which keeps its
 * correlations: a bias held at the bound by its own process noise stays
 * observable through them. An attitude variance, or any that is not a finite
 * number of the right sign (round-off of an absurd dt), by zeroing its row
 * and column: what is left is a principal submatrix of a positive matrix
 * (scaling attitude rows whose correlations near +-1 came out of huge values
 * and their round-off could leave P indefinite). Either way P stays positive
 * and the update that follows never meets a variance so large that its
 * round-off eats the result. Upper triangle only. Normally one comparison
 * per variance. */
static void cap_cov(int n, sd_real *P)
{
    int i, j;
    for (i = 1; i < n; i++) {
        const sd_real max = i < 4 ? SD_KF_VAR_MAX : SD_KF_BIAS_VAR_MAX, v = P[i * n + i];
        if (!(SD_FABS(v) <= max)) {
            const sd_real k =
                i >= 4 && SD_FINITE(v) && v > SD_C(0.0) ? SD_SQRT(max / v) : SD_C(0.0);
            P[i * n + i] = max;
            for (j = 1; j < i; j++)
                P[j * n + i] = k == SD_C(0.0) ? SD_C(0.0) : P[j * n + i] * k;
            for (j = i + 1; j < n; j++)
                P[i * n + j] = k == SD_C(0.0) ? SD_C(0.0) : P[i * n + j] * k;
        }
    }
}

int sd_kf_predict(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real gyr[3],
                  sd_real dt, int alone)
{
    sd_real th[3], qd[SD_KF_MAX_N - 1] = {SD_C(0.0)}, d[4];
    int i;
    for (i = 0; i < 3; i++)
        th[i] = (n == 7 ? gyr[i] - x[4 + i] : gyr[i]) * dt;
    for (i = 0; i < n - 1; i++)
        qd[i] = qd_rate[i] * dt;
    sd_kin_delta(th, d);
    if (!SD_FINITE(d[0])) /* |w dt| overflowed: finite but absurd input */
        return SD_FLAG_BAD_GYRO;
    /* the noise and the bias coupling through R of the prior q, as the
     * paper's G = Xi(q)/2 (and off the critical path of q (x) d); the bias
     * error turns the attitude by -dt/2 R (the paper's -Xi(q)/2) */
    predict_cov_n(n, P, x, n == 7 ? SD_C(0.5) * dt : SD_C(0.0), qd);
    sd_quat_mul(x, d, x);
    cap_cov(n, P);
    if (alone) { /* no update follows (it would mirror and renormalise) */
        mirror(n, P);
        sd_quat_normalize(x);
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
         * cap_cov; half the ceiling, clear of its round-off) and measured
         * better than that about every axis (r below it: not an ignored
         * axis, r = inf or 1e6): start again from the measurement, bias and
         * P kept */
        const sd_real unknown = SD_C(0.5) * SD_KF_VAR_MAX;
        if (P[n + 1] >= unknown && P[2 * n + 2] >= unknown && P[3 * n + 3] >= unknown &&
            r[1] < unknown && r[2] < unknown && r[3] < unknown) {
            int i;
            for (i = 0; i < 4; i++)
                x[i] = z[i];
        }
        sd_kf_quat_update(n, x, P, z, r);
    }
    return flags;
}
