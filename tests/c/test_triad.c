/* TRIAD (paper section 2.2): exact on noise-free vectors with both methods,
 * errors reported (never NaN, q untouched) on degenerate geometry. */
#include "check.h"
#include "truth.h"
#include "sd_batch.h"
#include "sd_quat.h"
#include "sd_triad.h"

static void rand_quat(sd_real q[4])
{
    int i;
    for (i = 0; i < 4; i++)
        q[i] = (sd_real)check_normal();
    sd_quat_normalize(q);
}

/* v_body = R(q)^T v_nav * scale */
static void to_body(const sd_real q[4], const double v[3], double scale, sd_real out[3])
{
    sd_real R[9];
    int i;
    sd_quat_to_dcm(q, R);
    for (i = 0; i < 3; i++)
        out[i] = (sd_real)(scale * ((double)R[i] * v[0] + (double)R[3 + i] * v[1] +
                                    (double)R[6 + i] * v[2]));
}

static void test_exact(sd_triad_method m, sd_frame frame)
{
    /* magnetic references: mid-latitude (dip ~65 deg), equator, near a pole */
    const double mags[3][3] = {{19.5, -1.2, 45.0}, {30.0, 5.0, 1.0}, {2.0, 1.0, 55.0}};
    sd_real acc_ref[3], mag_ref[3];
    double ar[3];
    int r, k, i;
    sd_frame_acc_ref(frame, acc_ref);
    for (i = 0; i < 3; i++)
        ar[i] = acc_ref[i];
    for (r = 0; r < 3; r++) {
        sd_triad_ref ref;
        double mr[3];
        for (i = 0; i < 3; i++) {
            mr[i] = frame == SD_FRAME_ENU
                        ? mags[r][i == 0 ? 1 : (i == 1 ? 0 : 2)] * (i == 2 ? -1 : 1)
                        : mags[r][i];
            mag_ref[i] = (sd_real)mr[i];
        }
        CHECK_EQ_INT(sd_triad_ref_init(&ref, acc_ref, mag_ref, m), SD_OK);
        for (k = 0; k < 2000; k++) {
            sd_real q[4], acc[3], mag[3], est[4], R[9];
            double e;
            rand_quat(q);
            /* any lengths: TRIAD only uses directions */
            to_body(q, ar, 9.80665 * (0.5 + check_uniform()), acc);
            to_body(q, mr, 0.5 + check_uniform(), mag);
            CHECK_EQ_INT(sd_triad(&ref, acc, mag, est), SD_OK);
            e = check_quat_angle(q, est);
            if (!(e <= TOL(1e-9, 1e-5)))
                fprintf(stderr, "  triad method %d frame %d: error %.3g rad\n", (int)m, (int)frame,
                        e);
            CHECK(e <= TOL(1e-9, 1e-5));
            CHECK(est[0] >= 0);
            /* unit to round-off: a product of two Shepperd conversions, not
             * renormalised (a few float ulps) */
            CHECK_NEAR(est[0] * est[0] + est[1] * est[1] + est[2] * est[2] + est[3] * est[3], 1.0,
                       TOL(1e-14, 4e-6));
            /* the matrix form is the same attitude */
            CHECK_EQ_INT(sd_triad_dcm(&ref, acc, mag, R), SD_OK);
            {
                sd_real Rq[9];
                sd_quat_to_dcm(q, Rq);
                for (i = 0; i < 9; i++)
                    CHECK_NEAR(R[i], Rq[i], TOL(1e-9, 1e-5));
            }
        }
    }
}

/* With a disturbed magnetometer the two methods differ as designed:
 * gravity-first keeps the accelerometer direction exact; balanced maps the
 * bisector of the two observations exactly onto the reference bisector. */
static void test_methods_differ(void)
{
    const sd_real acc_ref[3] = {0, 0, -1}, mag_ref[3] = {SD_C(0.4), 0, SD_C(0.9)};
    sd_triad_ref g, b;
    int k, i;
    CHECK_EQ_INT(sd_triad_ref_init(&g, acc_ref, mag_ref, SD_TRIAD_GRAVITY_FIRST), SD_OK);
    CHECK_EQ_INT(sd_triad_ref_init(&b, acc_ref, mag_ref, SD_TRIAD_BALANCED), SD_OK);
    for (k = 0; k < 200; k++) {
        sd_real q[4], acc[3], mag[3], qg[4], qb[4], v[3], u[3];
        double ar[3] = {0, 0, -1}, mr[3] = {0.4, 0, 0.9}, n1 = 0, n2 = 0, nb = 0, ns = 0;
        rand_quat(q);
        to_body(q, ar, 1.0, acc);
        to_body(q, mr, 1.0, mag);
        for (i = 0; i < 3; i++)
            mag[i] += (sd_real)(0.1 * check_normal()); /* ~6 deg of magnetic disturbance */
        CHECK_EQ_INT(sd_triad(&g, acc, mag, qg), SD_OK);
        CHECK_EQ_INT(sd_triad(&b, acc, mag, qb), SD_OK);
        sd_quat_rotate(qg, acc, v);
        for (i = 0; i < 3; i++)
            CHECK_NEAR(v[i], acc_ref[i], TOL(1e-12, 2e-6));
        /* bisector of the unit observations */
        for (i = 0; i < 3; i++) {
            n1 += (double)acc[i] * acc[i];
            n2 += (double)mag[i] * mag[i];
        }
        for (i = 0; i < 3; i++)
            u[i] = (sd_real)(acc[i] / sqrt(n1) + mag[i] / sqrt(n2));
        sd_quat_rotate(qb, u, v);
        for (i = 0; i < 3; i++) {
            double r = acc_ref[i] + mag_ref[i] / sqrt(0.97);
            nb += (double)v[i] * v[i];
            ns += r * r;
        }
        for (i = 0; i < 3; i++)
            CHECK_NEAR(v[i] / sqrt(nb), (acc_ref[i] + mag_ref[i] / sqrt(0.97)) / sqrt(ns),
                       TOL(1e-12, 3e-6));
        /* and the balanced estimate does not keep gravity exact */
        sd_quat_rotate(qb, acc, v);
        CHECK(fabs((double)v[2] + 1.0) > 1e-9 || fabs((double)v[0]) > 1e-6);
    }
}

/* Every unusable measurement: an error code, q untouched. */
static void check_bad(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3],
                      int expect)
{
    sd_real q[4] = {SD_C(0.1), SD_C(0.2), SD_C(0.3), SD_C(0.4)}, R[9];
    int st = sd_triad(ref, acc, mag, q), i;
    CHECK_EQ_INT(st, expect);
    CHECK(q[0] == SD_C(0.1) && q[1] == SD_C(0.2) && q[2] == SD_C(0.3) && q[3] == SD_C(0.4));
    for (i = 0; i < 9; i++)
        R[i] = SD_C(7.0);
    CHECK_EQ_INT(sd_triad_dcm(ref, acc, mag, R), expect);
    for (i = 0; i < 9; i++)
        CHECK(R[i] == SD_C(7.0));
}

static void test_degenerate(sd_triad_method m)
{
    const sd_real acc_ref[3] = {0, 0, -1}, mag_ref[3] = {20, 0, 45};
    volatile sd_real zero = 0;
    sd_real nan = zero / zero, inf = 1 / zero;
    sd_triad_ref ref;
    CHECK_EQ_INT(sd_triad_ref_init(&ref, acc_ref, mag_ref, m), SD_OK);
    {
        sd_real a[3] = {0.1f, -0.2f, -9.8f};
        sd_real par[3] = {0.2f, -0.4f, -19.6f}, anti[3] = {-0.01f, 0.02f, 0.98f};
        sd_real z[3] = {0, 0, 0}, tiny[3] = {1e-30f, 0, 0};
        sd_real good[3] = {20, 0, 45}, n1[3] = {20, 0, 45}, n2[3] = {0.1f, -0.2f, -9.8f};
        sd_real i1[3] = {20, 0, 45};
        check_bad(&ref, a, par, SD_ERR_PARALLEL);
        check_bad(&ref, a, anti, SD_ERR_PARALLEL);
        check_bad(&ref, a, a, SD_ERR_PARALLEL);
        check_bad(&ref, z, good, SD_ERR_ZERO_ACC);
        check_bad(&ref, tiny, good, SD_ERR_ZERO_ACC);
        check_bad(&ref, a, z, SD_ERR_ZERO_MAG);
        check_bad(&ref, z, z, SD_ERR_ZERO_ACC);
        n1[1] = nan;
        check_bad(&ref, a, n1, SD_ERR_NAN);
        n2[2] = nan;
        check_bad(&ref, n2, good, SD_ERR_NAN);
        i1[0] = inf;
        check_bad(&ref, a, i1, SD_ERR_NAN);
        i1[0] = -inf;
        check_bad(&ref, i1, good, SD_ERR_NAN);
    }
    /* just below and above the degeneracy threshold (sin = 1e-3) */
    {
        sd_real a[3] = {0, 0, -1}, near[3], ok[3], q[4] = {1, 0, 0, 0};
        double th = 5e-4;
        near[0] = (sd_real)sin(th), near[1] = 0, near[2] = (sd_real)-cos(th);
        check_bad(&ref, a, near, SD_ERR_PARALLEL);
        th = 0.05;
        ok[0] = (sd_real)sin(th), ok[1] = 0, ok[2] = (sd_real)-cos(th);
        CHECK_EQ_INT(sd_triad(&ref, a, ok, q), SD_OK);
        CHECK(check_quat_finite(q));
    }
    /* huge but finite vectors must not overflow into NaN (in float the
     * balanced triad's |t1|^2 overflows from ~1e19: refused) */
    {
        const double scale[2] = {1e18, 1.5e19};
        int k;
        for (k = 0; k < 2; k++) {
            const sd_real big = (sd_real)scale[k];
            sd_real a[3] = {0, 0, -big}, mg[3] = {SD_C(2.0) * big, 0, SD_C(4.5) * big};
            sd_real m1[3] = {SD_C(20.0), 0, SD_C(45.0)}; /* only acc huge */
            sd_real q[4] = {0, 0, 0, 0};
            int j;
            for (j = 0; j < 2; j++) {
                int st = sd_triad(&ref, a, j ? m1 : mg, q);
                if (st == SD_OK)
                    CHECK(check_quat_finite(q) &&
                          check_quat_angle(q, (const sd_real[4]){1, 0, 0, 0}) < 1e-3);
                else
                    CHECK(q[0] == 0 && q[1] == 0 && q[2] == 0 && q[3] == 0);
            }
        }
    }
}

static void test_ref_init(void)
{
    sd_triad_ref ref;
    volatile sd_real zero = 0;
    const sd_real a[3] = {0, 0, -1}, mg[3] = {20, 0, 45}, z[3] = {0, 0, 0}, par[3] = {0, 0, 5};
    sd_real n[3] = {20, 0, 45};
    n[2] = zero / zero;
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, mg, SD_TRIAD_BALANCED), SD_OK);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, mg, SD_TRIAD_GRAVITY_FIRST), SD_OK);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, z, mg, SD_TRIAD_BALANCED), SD_ERR_ZERO_ACC);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, z, SD_TRIAD_BALANCED), SD_ERR_ZERO_MAG);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, par, SD_TRIAD_GRAVITY_FIRST), SD_ERR_PARALLEL);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, n, SD_TRIAD_BALANCED), SD_ERR_NAN);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, mg, (sd_triad_method)7), SD_ERR_ARG);
    {
        sd_real r[3];
        sd_frame_acc_ref(SD_FRAME_NED, r);
        CHECK(r[0] == 0 && r[1] == 0 && r[2] == -1);
        sd_frame_acc_ref(SD_FRAME_ENU, r);
        CHECK(r[0] == 0 && r[1] == 0 && r[2] == 1);
    }
}

/* Batch: a sample without a usable magnetometer gives the tilt from gravity
 * with the last heading (yaw 0 before any: SD_FLAG_NO_MAG); one without a
 * usable accelerometer holds the last attitude (SD_FLAG_NO_MEAS); before the
 * first attitude the output is NaN with NOT_INIT. mag NULL: 6-axis data. */
static void test_batch(void)
{
    enum { N = 5 };
    sd_triad_ref ref;
    sd_real acc[N * 3], mag[N * 3], q[N * 4], q6[N * 4];
    unsigned char fl[N], fl6[N];
    volatile sd_real zero = 0;
    int k;
    truth_level_samples(&ref, N, acc, mag);
    mag[0] = zero / zero;               /* 0: no mag: tilt at yaw 0 */
    mag[3 * 2] = 0, mag[3 * 2 + 2] = 0; /* 2: zero mag: tilt, heading of 1 */
    acc[3 * 3 + 2] = 0;                 /* 3: zero acc: held */
    acc[3 * 1] = SD_C(1.0);             /* 1: tilted a little (and turned by TRIAD) */
    sd_batch_triad(&ref, NULL, N, acc, mag, q, fl);
    CHECK_EQ_INT(fl[0], SD_FLAG_NO_MAG);
    CHECK_NEAR(q[0], 1.0, TOL(1e-12, 1e-6));
    CHECK_EQ_INT(fl[1], 0);
    CHECK_EQ_INT(fl[2], SD_FLAG_NO_MAG);
    CHECK_EQ_INT(fl[3], SD_FLAG_NO_MEAS);
    {
        /* 2: level again, with sample 1's heading (yaw of 1, roll = pitch = 0) */
        sd_real r1, p1, y1, r2, p2, y2;
        sd_quat_to_euler(q + 4, &r1, &p1, &y1);
        sd_quat_to_euler(q + 8, &r2, &p2, &y2);
        CHECK(SD_FABS(p1) > SD_C(0.05));
        CHECK_NEAR(r2, 0.0, TOL(1e-9, 1e-5));
        CHECK_NEAR(p2, 0.0, TOL(1e-9, 1e-5));
        CHECK_NEAR(y2, y1, TOL(1e-9, 1e-5));
    }
    for (k = 0; k < 4; k++)
        CHECK(q[12 + k] == q[8 + k]);
    CHECK_EQ_INT(fl[4], 0);
    /* no magnetometer at all: every sample tilt-only, the first at yaw 0 */
    sd_batch_triad(&ref, NULL, N, acc, 0, q6, fl6);
    for (k = 0; k < N; k++)
        CHECK_EQ_INT(fl6[k], k == 3 ? SD_FLAG_NO_MEAS : SD_FLAG_NO_MAG);
    for (k = 0; k < N * 4; k++)
        CHECK(isfinite((double)q6[k]));
    acc[3 * 3 + 2] = zero / zero; /* and nothing before the first usable acc */
    acc[2] = zero / zero;
    sd_batch_triad(&ref, NULL, 1, acc, 0, q6, fl6);
    CHECK_EQ_INT(fl6[0], SD_FLAG_NO_MEAS | SD_FLAG_NOT_INIT);
    CHECK(q6[0] != q6[0]);
}

/* body "up" direction R(q)^T a */
static void body_up(const sd_real q[4], const sd_real a[3], sd_real out[3])
{
    sd_real c[4];
    sd_quat_conj(q, c);
    sd_quat_rotate(c, a, out);
}

/* The tilt from gravity alone: the measured up direction exactly, and
 * (a) with a prior, the prior's heading (the correction d = q (x) prior^*
 * turns about a horizontal axis: no vertical component); (b) without one,
 * ZYX yaw 0; upside down (the smallest rotation undefined) still finite.
 * Unusable acc: an error, q untouched. In NED and ENU. */
static void test_tilt(sd_frame frame)
{
    sd_triad_ref ref;
    sd_real a[3], m[3] = {20, 0, 45};
    int k, i;
    sd_frame_acc_ref(frame, a);
    CHECK_EQ_INT(sd_triad_ref_init(&ref, a, m, SD_TRIAD_BALANCED), SD_OK);
    for (k = 0; k < 2000; k++) {
        sd_real qt[4], prior[4], acc[3], up[3], z[4], d[4], pc[4], r, p, y;
        const double av[3] = {a[0], a[1], a[2]};
        rand_quat(qt);
        rand_quat(prior);
        to_body(qt, av, 9.81, acc);
        CHECK_EQ_INT(sd_triad_tilt(&ref, acc, prior, z), SD_OK);
        body_up(z, a, up);
        for (i = 0; i < 3; i++)
            CHECK_NEAR(up[i], acc[i] / 9.81, TOL(1e-9, 2e-5));
        sd_quat_conj(prior, pc);
        sd_quat_mul(z, pc, d);
        CHECK_NEAR(d[3], 0.0, TOL(1e-9, 2e-5));
        if (sd_triad_tilt(&ref, acc, 0, z) == SD_ERR_PARALLEL) {
            /* only looking straight up or down (acc along the body x axis) */
            CHECK(SD_FABS(acc[1]) + SD_FABS(acc[2]) < SD_C(0.03));
            continue;
        }
        body_up(z, a, up);
        for (i = 0; i < 3; i++)
            CHECK_NEAR(up[i], acc[i] / 9.81, TOL(1e-9, 2e-5));
        sd_quat_to_euler(z, &r, &p, &y);
        CHECK_NEAR(y, 0.0, TOL(1e-7, 2e-4));
        CHECK(z[0] >= 0);
    }
    {
        /* upside down: the specific force along -a in the body */
        sd_real acc[3], z[4], up[3], prior[4] = {1, 0, 0, 0};
        volatile sd_real zero = 0;
        for (i = 0; i < 3; i++)
            acc[i] = -9.81f * a[i];
        CHECK_EQ_INT(sd_triad_tilt(&ref, acc, prior, z), SD_OK);
        body_up(z, a, up);
        for (i = 0; i < 3; i++)
            CHECK_NEAR(up[i], -a[i], TOL(1e-9, 1e-5));
        CHECK_EQ_INT(sd_triad_tilt(&ref, acc, 0, z), SD_OK);
        CHECK(check_quat_finite(z));
        body_up(z, a, up);
        for (i = 0; i < 3; i++)
            CHECK_NEAR(up[i], -a[i], TOL(1e-9, 1e-5));
        z[0] = 7;
        acc[1] = zero / zero;
        CHECK_EQ_INT(sd_triad_tilt(&ref, acc, prior, z), SD_ERR_NAN);
        acc[0] = acc[1] = acc[2] = 0;
        CHECK_EQ_INT(sd_triad_tilt(&ref, acc, 0, z), SD_ERR_ZERO_ACC);
        CHECK(z[0] == 7);
    }
}

/* Units change only the lengths: acc in um/s^2 or g, mag in nT, gauss or
 * raw counts. The balanced triad's degeneracy test once squared the length
 * product and overflowed float32 near |acc| |mag| ~ 1e11. */
static void test_scales(sd_triad_method m)
{
    /* |acc|: g, m/s^2, mm/s^2, um/s^2; |mag|: T, gauss, uT, nT, raw-count-like */
    const double acc_len[4] = {1.0, 9.80665, 9.80665e3, 9.80665e6};
    const double mag_len[5] = {5e-5, 0.5, 50.0, 5e4, 1e6};
    sd_real acc_ref[3], mag_ref[3] = {SD_C(19.5), SD_C(-1.2), SD_C(45.0)};
    double ar[3], mr[3] = {19.5, -1.2, 45.0};
    sd_triad_ref ref;
    int a, b, k, i;
    sd_frame_acc_ref(SD_FRAME_NED, acc_ref);
    for (i = 0; i < 3; i++)
        ar[i] = acc_ref[i];
    CHECK_EQ_INT(sd_triad_ref_init(&ref, acc_ref, mag_ref, m), SD_OK);
    for (a = 0; a < 4; a++)
        for (b = 0; b < 5; b++)
            for (k = 0; k < 50; k++) {
                sd_real q[4], acc[3], mag[3], est[4];
                double e;
                rand_quat(q);
                to_body(q, ar, acc_len[a], acc);
                to_body(q, mr, mag_len[b] / 49.0, mag);
                CHECK_EQ_INT(sd_triad(&ref, acc, mag, est), SD_OK);
                e = check_quat_angle(q, est);
                if (!(e <= TOL(1e-9, 1e-5)))
                    fprintf(stderr, "  triad method %d, lengths %g %g: error %.3g rad\n", (int)m,
                            acc_len[a], mag_len[b], e);
                CHECK(e <= TOL(1e-9, 1e-5));
            }
}

/* Lengths far apart either way: exact up to a ratio of ~1e17, and beyond
 * ~1e19 (the ratio of squares overflows float) a clear error, never a NaN or
 * a wrong attitude with SD_OK. The balanced triad once took v1 as the longer:
 * |mag| 1e20 times |acc| returned a 63-degree error as a success. */
static void test_length_ratio(sd_triad_method m)
{
    const double acc_len[5] = {1e17, 1e-5, 1e18, 1e-6, 1.0};
    const double mag_len[5] = {1.0, 1e12, 1e-2, 1e16, 1e19};
    const int far[5] = {0, 0, 1, 1, 1}; /* ratios 1e17, 1e17, 1e20, 1e22, 1e19 */
    sd_real acc_ref[3], mag_ref[3] = {SD_C(19.5), SD_C(-1.2), SD_C(45.0)};
    double ar[3], mr[3] = {19.5, -1.2, 45.0};
    sd_triad_ref ref;
    int c, k, i;
    sd_frame_acc_ref(SD_FRAME_NED, acc_ref);
    for (i = 0; i < 3; i++)
        ar[i] = acc_ref[i];
    CHECK_EQ_INT(sd_triad_ref_init(&ref, acc_ref, mag_ref, m), SD_OK);
    for (c = 0; c < 5; c++)
        for (k = 0; k < 50; k++) {
            sd_real q[4], acc[3], mag[3], est[4] = {0, 0, 0, 0};
            int st;
            rand_quat(q);
            to_body(q, ar, acc_len[c], acc);
            to_body(q, mr, mag_len[c] / 49.0, mag);
            st = sd_triad(&ref, acc, mag, est);
            if (st == SD_OK) {
                CHECK(check_quat_finite(est) && check_quat_angle(q, est) <= TOL(1e-9, 1e-5));
            } else {
                CHECK(far[c] && sizeof(sd_real) == 4); /* double holds every ratio here */
                CHECK(est[0] == 0 && est[1] == 0 && est[2] == 0 && est[3] == 0);
            }
        }
}

int main(void)
{
    test_exact(SD_TRIAD_BALANCED, SD_FRAME_NED);
    test_exact(SD_TRIAD_GRAVITY_FIRST, SD_FRAME_NED);
    test_exact(SD_TRIAD_BALANCED, SD_FRAME_ENU);
    test_exact(SD_TRIAD_GRAVITY_FIRST, SD_FRAME_ENU);
    test_methods_differ();
    test_degenerate(SD_TRIAD_BALANCED);
    test_degenerate(SD_TRIAD_GRAVITY_FIRST);
    test_ref_init();
    test_batch();
    test_tilt(SD_FRAME_NED);
    test_tilt(SD_FRAME_ENU);
    test_scales(SD_TRIAD_BALANCED);
    test_scales(SD_TRIAD_GRAVITY_FIRST);
    test_length_ratio(SD_TRIAD_BALANCED);
    test_length_ratio(SD_TRIAD_GRAVITY_FIRST);
    return check_done("test_triad");
}
