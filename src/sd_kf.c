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
SD_HELPER sd_real dot3(const sd_real *SD_RESTRICT a, const sd_real *SD_RESTRICT b, int sb)
{
    return a[0] * b[0] + a[1] * b[sb] + a[2] * b[2 * sb];
}

/* p[j] -= k x[j] for j < m (m >= 1): a row of the update's rank-one
 * downdate from the diagonal on. Out of line on the AVR: few live values
 * across the float calls, so the pointers stay in registers. */
SD_HELPER void row_sub(sd_real *SD_RESTRICT p, const sd_real *SD_RESTRICT x, sd_real k,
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
    sd_real R[9] = {SD_C(1.0) - yy - zz, xy - wz, SD_C(0.0), xy + wz,  SD_C(1.0) - xx - zz,
                    SD_C(0.0),           xz - wy, yz + wx,   SD_C(0.0)};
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

int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real *r)
{
    if (!r)
        return SD_FLAG_REJECTED;
    if (n == 4)
        return quat_update(4, x, P, z, r);
    return quat_update(7, x, P, z, r);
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

int sd_kf_predict(int n, sd_real *x, sd_real *P, const sd_kf_model *m, const sd_real gyr[3],
                  sd_real dt, int alone)
{
    sd_real th[3], qd[SD_KF_MAX_N - 1] = {SD_C(0.0)}, d[4];
    int i, gap = !(SD_FINITE(gyr[0]) && SD_FINITE(gyr[1]) && SD_FINITE(gyr[2]));
    if (!(dt > SD_C(0.0)) || !SD_FINITE(dt))
        return SD_FLAG_BAD_DT | (gap ? SD_FLAG_BAD_GYRO : 0);
    if (!gap) {
        for (i = 0; i < 3; i++)
            th[i] = (n == 7 ? gyr[i] - x[4 + i] : gyr[i]) * dt;
        sd_kin_delta(th, d);
        gap = !SD_FINITE(d[0]); /* |w dt| overflowed: finite but absurd input */
    }
    /* a missing gyro sample: the attitude is held, and the rotation the
     * filter cannot see is noise of density gap_noise (no bias coupling:
     * nothing is integrated); the bias keeps its random walk */
    for (i = 0; i < n - 1; i++)
        qd[i] = (gap && i < 3 ? m->qgap : m->qd[i]) * dt;
    /* the noise and the bias coupling through R of the prior q, as the
     * paper's G = Xi(q)/2 (and off the critical path of q (x) d); the bias
     * error turns the attitude by -dt/2 R (the paper's -Xi(q)/2) */
    predict_cov_n(n, P, x, n == 7 && !gap ? SD_C(0.5) * dt : SD_C(0.0), qd);
    if (!gap)
        sd_quat_mul(x, d, x);
    cap_cov(n, P);
    if (alone) { /* no update follows (it would mirror and renormalise) */
        mirror(n, P);
        sd_quat_normalize(x);
    }
    return gap ? SD_FLAG_BAD_GYRO : 0;
}

void sd_kf_default_params(sd_ekf_params *p)
{
    /* density N = sigma_wn / sqrt(rate); K = sigma_rw * sqrt(rate) */
    const sd_real rs = SD_PAPER_SQRT_RATE;
    int i;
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
    /* a hand-held motion's unseen rotation as a random walk: RMS rate ~1
     * rad/s, correlation time ~0.5 s, density sqrt(2 tau) w_rms ~ 1 */
    p->gap_noise = SD_C(1.0);
}

/* 1 when each of the k values is a finite number >= 0 (> 0 when positive) */
static int in_range(const sd_real *v, int k, int positive)
{
    for (; k > 0; k--, v++)
        if (!SD_FINITE(*v) || !(*v > SD_C(0.0) || (!positive && *v == SD_C(0.0))))
            return 0;
    return 1;
}

int sd_kf_init(int n, sd_real *x, sd_real *P, sd_kf_model *m, int *initialized,
               const sd_ekf_params *p)
{
    int i, ok = (n == 4 || n == 7) && in_range(p->gyr_noise, 3, 0) && in_range(&p->p0, 1, 1) &&
                in_range(&p->gap_noise, 1, 0) &&
                (n == 4 || (in_range(p->bias_rw, 3, 0) && in_range(&p->p0_bias, 1, 1)));
    *initialized = 0;
    for (i = 0; i < 3; i++) {
        m->qd[i] = SD_C(0.25) * p->gyr_noise[i] * p->gyr_noise[i];
        m->qd[3 + i] = p->bias_rw[i] * p->bias_rw[i];
    }
    for (i = 0; i < 4; i++) {
        ok = ok && p->meas_var[i] > SD_C(0.0); /* inf: that component ignored */
        m->r[i] = p->meas_var[i];
    }
    m->qgap = SD_C(0.25) * p->gap_noise * p->gap_noise;
    m->p0 = p->p0;
    m->p0_bias = p->p0_bias;
    m->ok = (unsigned char)ok;
    sd_quat_identity(x);
    for (i = 4; i < n; i++)
        x[i] = SD_C(0.0);
    for (i = 0; i < n * n; i++)
        P[i] = SD_C(0.0);
    return ok ? SD_OK : SD_ERR_ARG;
}

void sd_kf_reset(int n, sd_real *x, sd_real *P, const sd_kf_model *m, const sd_real q0[4],
                 int heading_known)
{
    int i;
    for (i = 0; i < 4; i++)
        x[i] = q0[i];
    sd_quat_normalize(x);
    for (i = 4; i < n; i++)
        x[i] = SD_C(0.0);
    /* p0 I is the same in every orthonormal frame */
    for (i = 0; i < n * n; i++)
        P[i] = SD_C(0.0);
    for (i = 0; i < n; i++)
        P[i * n + i] = i < 4 ? m->p0 : m->p0_bias;
    if (!heading_known) /* navigation z: the heading, from no measurement */
        P[3 * n + 3] = SD_KF_VAR_MAX;
}

int sd_kf_step(int n, sd_real *x, sd_real *P, const sd_kf_model *m, int *initialized,
               const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
               const sd_real *mag, sd_real dt)
{
    sd_real z[4];
    int flags, st = mag ? sd_triad(ref, acc, mag, z) : SD_ERR_ZERO_MAG;
    if (!m->ok)
        return SD_FLAG_NOT_INIT | SD_FLAG_REJECTED;
    if (!*initialized) {
        /* the first attitude: TRIAD, else the tilt from gravity at yaw 0
         * with the heading unknown */
        int tilt = st != SD_OK && sd_triad_tilt(ref, acc, 0, z) == SD_OK;
        if (st != SD_OK && !tilt)
            return SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
        sd_kf_reset(n, x, P, m, z, !tilt);
        *initialized = 1;
        return tilt ? SD_FLAG_NO_MAG : 0;
    }
    flags = sd_kf_predict(n, x, P, m, gyr, dt, 0);
    if (st == SD_OK) {
        /* heading unknown (a long outage of the field, or a start without
         * it: its variance at the bound, cap_cov; half of it, clear of its
         * round-off) and measured better than that (r_z below it: not an
         * ignored axis, r = inf or 1e6): start again from the measurement,
         * bias and P kept */
        const sd_real unknown = SD_C(0.5) * SD_KF_VAR_MAX;
        if (P[3 * n + 3] >= unknown && m->r[3] < unknown) {
            int i;
            for (i = 0; i < 4; i++)
                x[i] = z[i];
        }
        sd_kf_quat_update(n, x, P, z, m->r);
    } else if (sd_triad_tilt(ref, acc, x, z) == SD_OK) {
        /* no usable magnetometer: z has the prediction's heading, and the
         * heading (navigation z) is ignored, its variance left to grow */
        const sd_real r[4] = {m->r[0], m->r[1], m->r[2], (sd_real)INFINITY};
        sd_kf_quat_update(n, x, P, z, r);
        flags |= SD_FLAG_NO_MAG;
    } else {
        mirror(n, P);
        sd_quat_normalize(x);
        flags |= SD_FLAG_NO_MEAS;
    }
    return flags;
}
