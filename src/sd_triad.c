#include "sd_triad.h"
#include "sd_quat.h"

/* Smallest |v1|^2 / |v2|^2 (and, as it overflows past ~3e38 in float, about
 * its inverse) the balanced triad accepts: the ratio and rho stay normal */
#ifdef SD_DOUBLE
#define SD_TRIAD_RATIO_MIN 1e-300
#else
#define SD_TRIAD_RATIO_MIN 1e-36f
#endif

/* Builds the orthonormal triad (columns t1 t2 t3 of T, row-major) from two
 * vectors, u1 = v1 / |v1|, u2 = v2 / |v2|:
 * Balanced:      t1 = (u1+u2)/|.|, t2 = (u2-u1)/|.|, t3 = t1 x t2 (eq. 4)
 * Gravity-first: t1 = u1, t2 = u1 x u2 / |.|, t3 = t1 x t2
 * Degenerate when sin(u1, u2) < min_sin. The balanced triad is built from
 * rho v2 +- v1, rho = |v1| / |v2| (the same directions, from two vectors of
 * one length: one root and one division for rho instead of two roots for the
 * lengths, and three multiplications fewer), whose lengths multiply to
 * 2 |v1|^2 sin: no cross product. */
static int make_triad(const sd_real v1[3], const sd_real v2[3], sd_triad_method m, sd_real min_sin,
                      sd_real T[9])
{
    sd_real t1[3], t2[3], t3[3], a, b, n;
    int i;
    for (i = 0; i < 3; i++)
        if (!SD_FINITE(v1[i]) || !SD_FINITE(v2[i]))
            return SD_ERR_NAN;
    a = v1[0] * v1[0] + v1[1] * v1[1] + v1[2] * v1[2];
    b = v2[0] * v2[0] + v2[1] * v2[1] + v2[2] * v2[2];
    if (!(a > SD_EPS * SD_EPS)) /* |v1| > SD_EPS */
        return SD_ERR_ZERO_ACC;
    if (!(b > SD_EPS * SD_EPS))
        return SD_ERR_ZERO_MAG;
    if (m == SD_TRIAD_BALANCED) {
        /* |v1|^2 / |v2|^2 must stay a normal number (float: lengths within
         * ~1e18 of each other): else rho and the length test lose their
         * precision, or rho overflows, and the pair is refused */
        const sd_real r2 = a / b, rho = SD_SQRT(r2), p = SD_C(2.0) * min_sin * a;
        if (!(r2 > SD_TRIAD_RATIO_MIN) || !SD_FINITE(r2))
            return SD_ERR_PARALLEL;
        for (i = 0; i < 3; i++) {
            sd_real y = rho * v2[i];
            t1[i] = y + v1[i];
            t2[i] = y - v1[i];
        }
        a = SD_SQRT(t1[0] * t1[0] + t1[1] * t1[1] + t1[2] * t1[2]);
        b = SD_SQRT(t2[0] * t2[0] + t2[1] * t2[1] + t2[2] * t2[2]);
        /* lengths, not squares: the test scales as |v1|^2 and holds in
         * float up to |v1| ~ 1e19 (the squared length product overflowed
         * near |v1| |v2| ~ 1e11); the ratio test above bounds |v2| */
        n = a * b;
        if (!(n > p) || !SD_FINITE(n)) /* |t1|^2 overflows near |v1| ~ 1e19 (float) */
            return SD_ERR_PARALLEL;
        n = SD_C(1.0) / n; /* 1 / |t1| = |t2| / (|t1| |t2|): one division for both */
        a *= n;
        b *= n;
        for (i = 0; i < 3; i++) {
            t1[i] *= b;
            t2[i] *= a;
        }
    } else {
        a = SD_C(1.0) / SD_SQRT(a);
        b = SD_C(1.0) / SD_SQRT(b);
        for (i = 0; i < 3; i++) {
            t1[i] = v1[i] * a;
            t3[i] = v2[i] * b;
        }
        sd_cross(t1, t3, t2);
        a = t2[0] * t2[0] + t2[1] * t2[1] + t2[2] * t2[2]; /* sin^2 */
        if (!(a > min_sin * min_sin))
            return SD_ERR_PARALLEL;
        a = SD_C(1.0) / SD_SQRT(a);
        for (i = 0; i < 3; i++)
            t2[i] *= a;
    }
    sd_cross(t1, t2, t3);
    for (i = 0; i < 3; i++) {
        T[3 * i + 0] = t1[i];
        T[3 * i + 1] = t2[i];
        T[3 * i + 2] = t3[i];
    }
    return SD_OK;
}

void sd_frame_acc_ref(sd_frame frame, sd_real out[3])
{
    out[0] = SD_C(0.0);
    out[1] = SD_C(0.0);
    out[2] = frame == SD_FRAME_ENU ? SD_C(1.0) : SD_C(-1.0);
}

int sd_triad_ref_init(sd_triad_ref *ref, const sd_real acc_ref[3], const sd_real mag_ref[3],
                      sd_triad_method method)
{
    int st;
    if (method != SD_TRIAD_BALANCED && method != SD_TRIAD_GRAVITY_FIRST)
        return SD_ERR_ARG;
    ref->method = method;
    ref->min_sin = SD_C(1e-3); /* ~0.06 deg between the observations */
    st = make_triad(acc_ref, mag_ref, method, ref->min_sin, ref->M);
    if (st == SD_OK) {
        int i;
        for (i = 0; i < 3; i++)
            ref->a[i] = acc_ref[i];
        sd_dcm_to_quat(ref->M, ref->qM);
    }
    return st;
}

int sd_triad_dcm(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3], sd_real R[9])
{
    sd_real B[9];
    int i, j, st = make_triad(acc, mag, ref->method, ref->min_sin, B);
    if (st != SD_OK)
        return st;
    /* R = M B^T maps body triad onto reference triad: v_nav = R v_body */
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++)
            R[3 * i + j] = ref->M[3 * i] * B[3 * j] + ref->M[3 * i + 1] * B[3 * j + 1] +
                           ref->M[3 * i + 2] * B[3 * j + 2];
    return SD_OK;
}

int sd_triad(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3], sd_real q[4])
{
    /* R = M B^T as quaternions: q = q(M) (x) q(B)^*, q(M) precomputed. One
     * Shepperd conversion of the body triad and one product are cheaper than
     * the 3x3 product and the conversion of R (27 multiplications). */
    sd_real B[9], qB[4];
    int st = make_triad(acc, mag, ref->method, ref->min_sin, B);
    if (st != SD_OK)
        return st;
    sd_dcm_to_quat_raw(B, qB);
    sd_quat_conj(qB, qB);
    sd_quat_mul(ref->qM, qB, q);
    sd_quat_positive(q); /* w >= 0, as sd_dcm_to_quat */
    return SD_OK;
}

/* out = R(q) v = v + w t + q_v x t, t = 2 q_v x v (unit q): two cross
 * products, less flash than sd_quat_rotate's matrix */
static void rotate(const sd_real q[4], const sd_real v[3], sd_real out[3])
{
    sd_real t[3], u[3];
    int i;
    sd_cross(q + 1, v, t);
    for (i = 0; i < 3; i++)
        t[i] += t[i];
    sd_cross(q + 1, t, u);
    for (i = 0; i < 3; i++)
        out[i] = v[i] + q[0] * t[i] + u[i];
}

/* q = the smallest rotation turning unit u onto unit v, [1 + u.v, u x v]
 * normalised; for u = -v (no smallest one) the half turn about `axis` (a
 * unit vector perpendicular to v) */
static void rot_between(const sd_real u[3], const sd_real v[3], const sd_real axis[3], sd_real q[4])
{
    int i;
    sd_cross(u, v, q + 1);
    q[0] = SD_C(1.0) + u[0] * v[0] + u[1] * v[1] + u[2] * v[2];
    if (!(q[0] > SD_EPS)) {
        q[0] = SD_C(0.0);
        for (i = 0; i < 3; i++)
            q[1 + i] = axis[i];
    }
    sd_quat_normalize(q);
}

/* o = v / |v|; 0 when v is not finite or has no length */
SD_HELPER int unit(const sd_real v[3], sd_real o[3])
{
    sd_real n = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
    int i;
    if (!(n > SD_EPS * SD_EPS) || !SD_FINITE(n))
        return 0;
    n = SD_C(1.0) / SD_SQRT(n);
    for (i = 0; i < 3; i++)
        o[i] = v[i] * n;
    return 1;
}

int sd_triad_tilt(const sd_triad_ref *ref, const sd_real acc[3], const sd_real *q_prior,
                  sd_real q[4])
{
    static const sd_real ex[3] = {SD_C(1.0), SD_C(0.0), SD_C(0.0)};
    sd_real u[3], a[3], w[3], d[4];
    int i;
    for (i = 0; i < 3; i++)
        if (!SD_FINITE(acc[i]))
            return SD_ERR_NAN;
    if (!unit(acc, u))
        return SD_ERR_ZERO_ACC;
    if (!q_prior) {
        /* yaw 0: the classic TRIAD with the body x axis as the second
         * observation and the navigation x axis as its reference (the
         * body x axis's horizontal part then lies along it); looking
         * straight up or down: SD_ERR_PARALLEL, no yaw */
        sd_triad_ref r;
        sd_triad_ref_init(&r, ref->a, ex, SD_TRIAD_GRAVITY_FIRST);
        return sd_triad(&r, acc, ex, q);
    }
    unit(ref->a, a);
    rotate(q_prior, u, w);
    rot_between(w, a, ex, d);
    sd_quat_mul(d, q_prior, q);
    sd_quat_normalize(q);
    return SD_OK;
}
