/* Quaternion algebra, DCM <-> quaternion and ZYX Euler conversions. */
#include "check.h"
#include "sd_quat.h"

static void rand_quat(sd_real q[4])
{
    int i;
    for (i = 0; i < 4; i++)
        q[i] = (sd_real)check_normal();
    sd_quat_normalize(q);
}

/* q for a rotation of angle about a unit axis (computed in double) */
static void axis_angle(const double axis[3], double angle, sd_real q[4])
{
    double n = sqrt(axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]);
    double s = sin(angle / 2) / n;
    q[0] = (sd_real)cos(angle / 2);
    q[1] = (sd_real)(axis[0] * s);
    q[2] = (sd_real)(axis[1] * s);
    q[3] = (sd_real)(axis[2] * s);
}

static double max_abs_diff(const sd_real *a, const sd_real *b, int n)
{
    double m = 0.0;
    int i;
    for (i = 0; i < n; i++)
        if (fabs((double)a[i] - (double)b[i]) > m || a[i] != a[i] || b[i] != b[i])
            m = (a[i] != a[i] || b[i] != b[i]) ? INFINITY : fabs((double)a[i] - (double)b[i]);
    return m;
}

static void test_algebra(void)
{
    const double tol = TOL(1e-14, 2e-6);
    sd_real id[4], a[4], b[4], c[4], ab[4], abc1[4], bc[4], abc2[4], t[4], ac[4], bcj[4], acj[4];
    int k;
    sd_quat_identity(id);
    for (k = 0; k < 200; k++) {
        rand_quat(a);
        rand_quat(b);
        rand_quat(c);
        /* identity is neutral on both sides */
        sd_quat_mul(a, id, t);
        CHECK(max_abs_diff(t, a, 4) <= tol);
        sd_quat_mul(id, a, t);
        CHECK(max_abs_diff(t, a, 4) <= tol);
        /* associativity */
        sd_quat_mul(a, b, ab);
        sd_quat_mul(ab, c, abc1);
        sd_quat_mul(b, c, bc);
        sd_quat_mul(a, bc, abc2);
        CHECK(max_abs_diff(abc1, abc2, 4) <= 4 * tol);
        /* q (x) q* = identity for a unit q */
        sd_quat_conj(a, ac);
        sd_quat_mul(a, ac, t);
        CHECK(max_abs_diff(t, id, 4) <= 2 * tol);
        sd_quat_mul(ac, a, t);
        CHECK(max_abs_diff(t, id, 4) <= 2 * tol);
        /* (a b)* = b* a* */
        sd_quat_conj(ab, t);
        sd_quat_conj(b, bcj);
        sd_quat_mul(bcj, ac, acj);
        CHECK(max_abs_diff(t, acj, 4) <= 2 * tol);
        /* the norm is multiplicative */
        CHECK_NEAR(sqrt(ab[0] * ab[0] + ab[1] * ab[1] + ab[2] * ab[2] + ab[3] * ab[3]), 1.0,
                   2 * tol);
        /* non-commutative in general, but out may alias either input */
        t[0] = a[0], t[1] = a[1], t[2] = a[2], t[3] = a[3];
        sd_quat_mul(t, b, t);
        CHECK(max_abs_diff(t, ab, 4) == 0.0);
        t[0] = b[0], t[1] = b[1], t[2] = b[2], t[3] = b[3];
        sd_quat_mul(a, t, t);
        CHECK(max_abs_diff(t, ab, 4) == 0.0);
    }
    /* Hamilton: i j = k, j k = i, k i = j, i i = -1 */
    {
        sd_real i_[4] = {0, 1, 0, 0}, j_[4] = {0, 0, 1, 0}, k_[4] = {0, 0, 0, 1};
        sd_real m1[4] = {-1, 0, 0, 0};
        sd_quat_mul(i_, j_, t);
        CHECK(max_abs_diff(t, k_, 4) == 0.0);
        sd_quat_mul(j_, k_, t);
        CHECK(max_abs_diff(t, i_, 4) == 0.0);
        sd_quat_mul(k_, i_, t);
        CHECK(max_abs_diff(t, j_, 4) == 0.0);
        sd_quat_mul(i_, i_, t);
        CHECK(max_abs_diff(t, m1, 4) == 0.0);
    }
}

static void test_normalize(void)
{
    sd_real q[4] = {3, 0, 4, 0};
    sd_real z[4] = {0, 0, 0, 0};
    volatile sd_real zero = 0;
    sd_real n[4];
    CHECK_EQ_INT(sd_quat_normalize(q), 0);
    CHECK_NEAR(q[0], 0.6, TOL(1e-15, 1e-7));
    CHECK_NEAR(q[2], 0.8, TOL(1e-15, 1e-7));
    CHECK_EQ_INT(sd_quat_normalize(z), SD_ERR_ARG);
    CHECK(z[0] == 1 && z[1] == 0 && z[2] == 0 && z[3] == 0);
    n[0] = zero / zero, n[1] = 0, n[2] = 0, n[3] = 1;
    CHECK_EQ_INT(sd_quat_normalize(n), SD_ERR_ARG);
    CHECK(n[0] == 1 && n[1] == 0 && n[2] == 0 && n[3] == 0);
    n[0] = 1 / zero, n[1] = 0, n[2] = 0, n[3] = 0;
    CHECK_EQ_INT(sd_quat_normalize(n), SD_ERR_ARG);
    CHECK(check_quat_finite(n));
}

static void test_rotation(void)
{
    const double tol = TOL(1e-14, 2e-6);
    sd_real q[4], R[9], v[3], out[3], p[4], qc[4], t[4], a[4], b[4], ab[4], Ra[9], Rb[9], Rab[9];
    int k, i, j;
    /* active body -> nav: 90 deg about z maps body x onto nav y */
    {
        const double z[3] = {0, 0, 1};
        sd_real x[3] = {1, 0, 0};
        axis_angle(z, 3.14159265358979323846 / 2, q);
        sd_quat_rotate(q, x, out);
        CHECK_NEAR(out[0], 0.0, tol);
        CHECK_NEAR(out[1], 1.0, tol);
        CHECK_NEAR(out[2], 0.0, tol);
    }
    for (k = 0; k < 200; k++) {
        rand_quat(q);
        for (i = 0; i < 3; i++)
            v[i] = (sd_real)check_normal();
        /* R(q) v == q (x) [0 v] (x) q* */
        sd_quat_rotate(q, v, out);
        p[0] = 0, p[1] = v[0], p[2] = v[1], p[3] = v[2];
        sd_quat_conj(q, qc);
        sd_quat_mul(q, p, t);
        sd_quat_mul(t, qc, t);
        CHECK(fabs((double)t[0]) <= 8 * tol);
        CHECK(max_abs_diff(out, t + 1, 3) <= 8 * tol);
        /* orthonormal, det +1 */
        sd_quat_to_dcm(q, R);
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++) {
                double d =
                    (double)R[i] * R[j] + (double)R[3 + i] * R[3 + j] + (double)R[6 + i] * R[6 + j];
                CHECK_NEAR(d, i == j ? 1.0 : 0.0, 4 * tol);
            }
        CHECK_NEAR((double)R[0] * (R[4] * R[8] - R[5] * R[7]) -
                       (double)R[1] * (R[3] * R[8] - R[5] * R[6]) +
                       (double)R[2] * (R[3] * R[7] - R[4] * R[6]),
                   1.0, 8 * tol);
        /* R(a b) = R(a) R(b): composition order of Hamilton products */
        rand_quat(a);
        rand_quat(b);
        sd_quat_mul(a, b, ab);
        sd_quat_to_dcm(a, Ra);
        sd_quat_to_dcm(b, Rb);
        sd_quat_to_dcm(ab, Rab);
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++)
                CHECK_NEAR(Rab[3 * i + j],
                           (double)Ra[3 * i] * Rb[j] + (double)Ra[3 * i + 1] * Rb[3 + j] +
                               (double)Ra[3 * i + 2] * Rb[6 + j],
                           8 * tol);
        /* q and -q give the same matrix */
        for (i = 0; i < 4; i++)
            t[i] = -q[i];
        sd_quat_to_dcm(t, Rab);
        CHECK(max_abs_diff(R, Rab, 9) <= tol);
    }
}

/* DCM -> quat -> DCM at every angle, with emphasis on the neighbourhood of
 * 180 deg where the paper's eq. 2 (divide by q4 = cos(angle/2)) breaks. */
static void check_dcm_round_trip(const double axis[3], double angle, double tol)
{
    sd_real q[4], R[9], q2[4], R2[9];
    double e;
    axis_angle(axis, angle, q);
    sd_quat_to_dcm(q, R);
    sd_dcm_to_quat(R, q2);
    CHECK(check_quat_finite(q2));
    CHECK(q2[0] >= 0);
    CHECK_NEAR(q2[0] * q2[0] + q2[1] * q2[1] + q2[2] * q2[2] + q2[3] * q2[3], 1.0, 2 * tol);
    e = check_quat_angle(q, q2);
    if (!(e <= tol))
        fprintf(stderr, "  dcm round trip: axis (%g %g %g) angle %.17g: error %.3g rad\n", axis[0],
                axis[1], axis[2], angle, e);
    CHECK(e <= tol);
    sd_quat_to_dcm(q2, R2);
    CHECK(max_abs_diff(R, R2, 9) <= 2 * tol);
}

static void test_dcm_round_trip(void)
{
    const double pi = 3.14159265358979323846;
    const double tol = TOL(1e-13, 2e-6);
    const double axes[7][3] = {{1, 0, 0}, {0, 1, 0},  {0, 0, 1}, {-1, 0, 0},
                               {1, 1, 0}, {1, -2, 3}, {0, 1, -1}};
    int a, k;
    for (a = 0; a < 7; a++) {
        /* every angle on a grid over a full turn */
        for (k = 0; k <= 720; k++)
            check_dcm_round_trip(axes[a], -2 * pi + k * (4 * pi / 720), tol);
        /* approaching 180 deg from both sides, down to round-off */
        for (k = 1; k <= 15; k++) {
            double d = pow(10.0, -k);
            check_dcm_round_trip(axes[a], pi - d, tol);
            check_dcm_round_trip(axes[a], pi + d, tol);
        }
        check_dcm_round_trip(axes[a], pi, tol);
    }
    /* random attitudes */
    for (k = 0; k < 2000; k++) {
        double ax[3];
        ax[0] = check_normal(), ax[1] = check_normal(), ax[2] = check_normal();
        check_dcm_round_trip(ax, (2 * check_uniform() - 1) * pi, tol);
    }
    /* the exact 180 deg matrices: diag(1,-1,-1) etc. */
    {
        sd_real R[9] = {1, 0, 0, 0, -1, 0, 0, 0, -1}, q[4];
        sd_dcm_to_quat(R, q);
        CHECK_NEAR(fabs((double)q[1]), 1.0, tol);
        CHECK_NEAR(q[0], 0.0, tol);
        R[0] = -1, R[4] = 1, R[8] = -1;
        sd_dcm_to_quat(R, q);
        CHECK_NEAR(fabs((double)q[2]), 1.0, tol);
        R[0] = -1, R[4] = -1, R[8] = 1;
        sd_dcm_to_quat(R, q);
        CHECK_NEAR(fabs((double)q[3]), 1.0, tol);
    }
}

/* R = Rz(yaw) Ry(pitch) Rx(roll), built by hand in double */
static void zyx_dcm(double r, double p, double y, double R[9])
{
    double cr = cos(r), sr = sin(r), cp = cos(p), sp = sin(p), cy = cos(y), sy = sin(y);
    R[0] = cy * cp, R[1] = cy * sp * sr - sy * cr, R[2] = cy * sp * cr + sy * sr;
    R[3] = sy * cp, R[4] = sy * sp * sr + cy * cr, R[5] = sy * sp * cr - cy * sr;
    R[6] = -sp, R[7] = cp * sr, R[8] = cp * cr;
}

static void test_euler(void)
{
    const double pi = 3.14159265358979323846;
    const double tol = TOL(1e-13, 3e-6);
    int k, i;
    for (k = 0; k < 5000; k++) {
        double r = (2 * check_uniform() - 1) * pi * 0.999;
        double p = (2 * check_uniform() - 1) * pi / 2 * 0.98; /* |pitch| < 88.2 deg */
        double y = (2 * check_uniform() - 1) * pi * 0.999;
        double Rh[9];
        sd_real q[4], R[9], rr, pp, yy;
        sd_euler_to_quat((sd_real)r, (sd_real)p, (sd_real)y, q);
        CHECK_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0, tol);
        /* the angles mean Rz(yaw) Ry(pitch) Rx(roll) */
        zyx_dcm(r, p, y, Rh);
        sd_quat_to_dcm(q, R);
        for (i = 0; i < 9; i++)
            CHECK_NEAR(R[i], Rh[i], 2 * tol);
        sd_quat_to_euler(q, &rr, &pp, &yy);
        /* pitch 88 deg amplifies round-off in roll/yaw by 1/cos(pitch) ~ 30 */
        CHECK_NEAR(rr, r, 40 * tol);
        CHECK_NEAR(pp, p, 40 * tol);
        CHECK_NEAR(yy, y, 40 * tol);
    }
}

/* At +-90 deg pitch roll and yaw are not separable; the angles returned must
 * still be finite and describe the input attitude. */
static void test_gimbal_lock(void)
{
    const double pi = 3.14159265358979323846;
    const double tol = TOL(1e-6, 2e-3); /* ~sqrt(eps): the singularity costs half the digits */
    const double deltas[5] = {0.0, 1e-12, 1e-9, 1e-6, 1e-4};
    int s, k, d;
    for (s = -1; s <= 1; s += 2)
        for (d = 0; d < 5; d++)
            for (k = 0; k < 50; k++) {
                double r = (2 * check_uniform() - 1) * pi * 0.999;
                double y = (2 * check_uniform() - 1) * pi * 0.999;
                double p = s * (pi / 2 - deltas[d]);
                double e;
                sd_real q[4], q2[4], rr, pp, yy;
                sd_euler_to_quat((sd_real)r, (sd_real)p, (sd_real)y, q);
                sd_quat_to_euler(q, &rr, &pp, &yy);
                CHECK(isfinite((double)rr) && isfinite((double)pp) && isfinite((double)yy));
                CHECK_NEAR(pp, p, TOL(2e-6, 2e-3));
                sd_euler_to_quat(rr, pp, yy, q2);
                e = check_quat_angle(q, q2);
                if (!(e <= tol))
                    fprintf(
                        stderr,
                        "  gimbal lock: pitch %+.0f deg - %g: (r %.6f y %.6f) -> (r %.6f y %.6f), "
                        "attitude error %.3g rad\n",
                        s * 90.0, deltas[d], r, y, (double)rr, (double)yy, e);
                CHECK(e <= tol);
            }
    /* a slightly non-unit quaternion at 90 deg pitch must not give asin(>1) = NaN */
    {
        sd_real q[4], rr, pp, yy;
        sd_euler_to_quat(SD_C(0.3), SD_PI / 2, SD_C(-0.2), q);
        for (k = 0; k < 4; k++)
            q[k] *= SD_C(1.0) + TOL(1e-12, 1e-5);
        sd_quat_to_euler(q, &rr, &pp, &yy);
        CHECK(isfinite((double)rr) && isfinite((double)pp) && isfinite((double)yy));
        CHECK_NEAR(pp, pi / 2, TOL(2e-6, 4e-3));
    }
}

static void test_align(void)
{
    sd_real a[4] = {1, 0, 0, 0}, b[4] = {-0.9f, 0.1f, 0.3f, 0.2f}, c[4];
    int i;
    for (i = 0; i < 4; i++)
        c[i] = b[i];
    CHECK_EQ_INT(sd_quat_align(a, c), 1);
    for (i = 0; i < 4; i++)
        CHECK(c[i] == -b[i]);
    CHECK_EQ_INT(sd_quat_align(a, c), 0);
    for (i = 0; i < 4; i++)
        CHECK(c[i] == -b[i]);
}

int main(void)
{
    test_algebra();
    test_normalize();
    test_rotation();
    test_dcm_round_trip();
    test_euler();
    test_gimbal_lock();
    test_align();
    return check_done("test_quat");
}
