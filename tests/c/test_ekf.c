/* The paper's EKF and augmented EKF (section 3): covariance exactly symmetric
 * and positive definite over long noisy runs, prediction-only on unusable
 * samples, quaternion sign invariance, gyro-bias convergence. */
#include "check.h"
#include "truth.h"
#include "sd_ekf.h"
#include "sd_ekf_rw.h"
#include "sd_kinematics.h"
#include "sd_quat.h"
#include "sd_triad.h"

/* ---- truth: tests/c/truth.h integrates this rate ---- */

/* smooth body rate, rad/s: a few incommensurate sinusoids per axis */
static void truth_rate(double t, double w[3])
{
    w[0] = 0.6 * sin(0.31 * t) + 0.3 * sin(1.7 * t + 1.0);
    w[1] = 0.5 * sin(0.23 * t + 2.0) + 0.2 * sin(2.3 * t);
    w[2] = 0.7 * sin(0.17 * t + 0.5) + 0.3 * sin(1.1 * t + 3.0);
}

static const double ZERO3[3] = {0, 0, 0};
static const double G_NED[3] = {0, 0, -9.81};      /* specific force at rest, NED */
static const double M_NED[3] = {19.5, -1.2, 45.0}; /* µT */

static void sensors(const truth *s, const double w[3], const double bias[3], sd_real gyr[3],
                    sd_real acc[3], sd_real mag[3])
{
    int i;
    for (i = 0; i < 3; i++)
        gyr[i] = (sd_real)(w[i] + bias[i] + 0.003 * check_normal());
    truth_body_vec(s->q, G_NED, 0.05, acc);
    truth_body_vec(s->q, M_NED, 0.5, mag);
}

static double err_to_truth(const sd_real q[4], const truth *s)
{
    sd_real t[4];
    int i;
    for (i = 0; i < 4; i++)
        t[i] = (sd_real)s->q[i];
    return check_quat_angle(q, t);
}

static sd_real zero_div_nan(void)
{
    volatile sd_real zero = 0;
    return zero / zero;
}

/* ---- covariance checks ---- */
static int all_finite(const sd_real *v, int m)
{
    int i;
    for (i = 0; i < m; i++)
        if (!isfinite((double)v[i]))
            return 0;
    return 1;
}

static int exactly_symmetric(const sd_real *P, int n)
{
    int i, j;
    for (i = 0; i < n; i++)
        for (j = i + 1; j < n; j++)
            if (P[i * n + j] != P[j * n + i])
                return 0;
    return 1;
}

/* Cholesky of the sd_real matrix, in sd_real arithmetic (what the filter
 * itself would face). Returns 1 when every pivot is positive and finite. */
static int cholesky_ok(const sd_real *P, int n)
{
    sd_real L[49];
    int i, j, k;
    for (i = 0; i < n; i++)
        for (j = 0; j <= i; j++) {
            sd_real s = P[i * n + j];
            for (k = 0; k < j; k++)
                s -= L[i * n + k] * L[j * n + k];
            if (i == j) {
                if (!(s > 0) || !isfinite((double)s))
                    return 0;
                L[i * n + i] = SD_SQRT(s);
            } else {
                L[i * n + j] = s / L[j * n + j];
            }
        }
    return 1;
}

/* finite, and positive definite by a Cholesky in sd_real */
static int cov_ok(const sd_real *P, int n)
{
    return all_finite(P, n * n) && cholesky_ok(P, n);
}

static void make_ref(sd_triad_ref *ref)
{
    sd_real a[3], m[3];
    int i;
    sd_frame_acc_ref(SD_FRAME_NED, a);
    for (i = 0; i < 3; i++)
        m[i] = (sd_real)M_NED[i];
    CHECK_EQ_INT(sd_triad_ref_init(ref, a, m, SD_TRIAD_BALANCED), SD_OK);
}

/* Both filters with the paper's defaults on the reference above; the tests
 * that run "one of them" pick it with `augmented` (1: the 7-state ekf_rw). */
typedef struct {
    sd_triad_ref ref;
    sd_ekf f;
    sd_ekf_rw g;
} filters;

static void filters_init(filters *b)
{
    sd_ekf_params pe;
    sd_ekf_rw_params pr;
    make_ref(&b->ref);
    sd_ekf_default_params(&pe);
    sd_ekf_init(&b->f, &pe);
    sd_ekf_rw_default_params(&pr);
    sd_ekf_rw_init(&b->g, &pr);
}

static int filters_step(filters *b, int augmented, const sd_real gyr[3], const sd_real acc[3],
                        const sd_real mag[3], sd_real dt)
{
    return augmented ? sd_ekf_rw_step(&b->g, &b->ref, gyr, acc, mag, dt)
                     : sd_ekf_step(&b->f, &b->ref, gyr, acc, mag, dt);
}

/* state (quaternion first), covariance and state size of the one picked */
static const sd_real *filters_x(const filters *b, int augmented)
{
    return augmented ? b->g.x : b->f.q;
}

static const sd_real *filters_P(const filters *b, int augmented)
{
    return augmented ? b->g.P : b->f.P;
}

static int filters_n(int augmented)
{
    return augmented ? 7 : 4;
}

/* 100k noisy steps at 100 Hz with the occasional unusable sample. */
static void test_covariance_long(int augmented)
{
    const long N = 100000;
    /* the standard EKF has no bias state (and the paper's tuning trusts the
     * gyro for minutes), so only the augmented one gets a biased gyro */
    const double bias_rw[3] = {0.01, -0.02, 0.005};
    const double *bias = augmented ? bias_rw : ZERO3;
    const sd_real dt = SD_C(0.01);
    const sd_real *P, *x;
    const int n = filters_n(augmented);
    filters b;
    truth s = {{1, 0, 0, 0}, 0};
    long k, bad_sym = 0, bad_pd = 0, bad_state = 0, rejected = 0;
    volatile sd_real zero = 0;
    double max_err = 0;
    filters_init(&b);
    P = filters_P(&b, augmented), x = filters_x(&b, augmented);
    for (k = 0; k < N; k++) {
        double w[3];
        sd_real gyr[3], acc[3], mag[3];
        int fl;
        truth_step(&s, (double)dt, w, truth_rate);
        sensors(&s, w, bias, gyr, acc, mag);
        if (k % 997 == 500)
            acc[1] = zero / zero;
        if (k % 1499 == 700)
            mag[0] = mag[1] = mag[2] = 0;
        /* violent samples (saturated gyro, 0.35 rad kick): early, since the
         * paper's tuning takes ~140 s (time constant) to shed the error */
        if (k == 1000 || k == 20000)
            gyr[0] = SD_C(35.0);
        fl = filters_step(&b, augmented, gyr, acc, mag, dt);
        if (fl & SD_FLAG_REJECTED)
            rejected++;
        if (!exactly_symmetric(P, n))
            bad_sym++;
        if (!cholesky_ok(P, n))
            bad_pd++;
        {
            if (!all_finite(x, n) ||
                fabs((double)x[0] * x[0] + (double)x[1] * x[1] + (double)x[2] * x[2] +
                     (double)x[3] * x[3] - 1.0) > TOL(1e-12, 1e-5))
                bad_state++;
        }
        if (k > N - N / 10)
            max_err = fmax(max_err, err_to_truth(x, &s));
    }
    if (bad_sym || bad_pd || bad_state || rejected)
        fprintf(stderr, "  %s: %ld non-symmetric, %ld not PD, %ld bad state, %ld rejected of %ld\n",
                augmented ? "ekf_rw" : "ekf", bad_sym, bad_pd, bad_state, rejected, N);
    CHECK_EQ_INT(bad_sym, 0);
    CHECK_EQ_INT(bad_pd, 0);
    CHECK_EQ_INT(bad_state, 0);
    CHECK_EQ_INT(rejected, 0);
    /* and it still tracks (measured ~0.006 rad; TRIAD alone ~0.03) */
    if (!(max_err < 0.02))
        fprintf(stderr, "  %s: max error over the last 10%% %.3g rad\n",
                augmented ? "ekf_rw" : "ekf", max_err);
    CHECK(max_err < 0.02);
}

/* On the same noisy data the filters beat TRIAD alone (RMS over 60 s). */
static void test_beats_triad(void)
{
    const double nobias[3] = {0, 0, 0};
    const sd_real dt = SD_C(0.01);
    filters b;
    truth s = {{1, 0, 0, 0}, 0};
    double se_t = 0, se_e = 0, se_r = 0;
    long k, n = 0;
    filters_init(&b);
    for (k = 0; k < 6000; k++) {
        double w[3];
        sd_real gyr[3], acc[3], mag[3], z[4];
        truth_step(&s, (double)dt, w, truth_rate);
        sensors(&s, w, nobias, gyr, acc, mag);
        CHECK_EQ_INT(sd_triad(&b.ref, acc, mag, z), SD_OK);
        filters_step(&b, 0, gyr, acc, mag, dt);
        filters_step(&b, 1, gyr, acc, mag, dt);
        if (k >= 1000) {
            double e;
            e = err_to_truth(z, &s), se_t += e * e;
            e = err_to_truth(b.f.q, &s), se_e += e * e;
            e = err_to_truth(b.g.x, &s), se_r += e * e;
            n++;
        }
    }
    se_t = sqrt(se_t / n), se_e = sqrt(se_e / n), se_r = sqrt(se_r / n);
    if (!(se_e < 0.3 * se_t && se_r < 0.3 * se_t))
        fprintf(stderr, "  rms error: triad %.4g, ekf %.4g, ekf_rw %.4g rad\n", se_t, se_e, se_r);
    CHECK(se_e < 0.3 * se_t);
    CHECK(se_r < 0.3 * se_t);
}

/* An unusable accelerometer sample: the prediction alone, flagged. */
static void test_nan_acc(void)
{
    volatile sd_real zero = 0;
    const sd_real dt = SD_C(0.01);
    sd_real gyr[3] = {SD_C(0.1), SD_C(-0.2), SD_C(0.3)}, acc[3], mag[3];
    filters b;
    sd_ekf fp;
    sd_ekf_rw gp;
    truth s = {{0.9, 0.1, -0.3, 0.3}, 0};
    double nn = sqrt(0.81 + 0.01 + 0.09 + 0.09);
    int i, fl;
    for (i = 0; i < 4; i++)
        s.q[i] /= nn;
    filters_init(&b);
    /* uninitialised + unusable: stays uninitialised */
    sensors(&s, ZERO3, ZERO3, gyr, acc, mag);
    acc[0] = zero / zero;
    CHECK_EQ_INT(sd_ekf_step(&b.f, &b.ref, gyr, acc, mag, dt), SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS);
    CHECK_EQ_INT(b.f.initialized, 0);
    CHECK_EQ_INT(sd_ekf_rw_step(&b.g, &b.ref, gyr, acc, mag, dt),
                 SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS);
    CHECK_EQ_INT(b.g.initialized, 0);
    /* initialise and run a little */
    for (i = 0; i < 100; i++) {
        double ww[3];
        truth_step(&s, (double)dt, ww, truth_rate);
        sensors(&s, ww, ZERO3, gyr, acc, mag);
        sd_ekf_step(&b.f, &b.ref, gyr, acc, mag, dt);
        sd_ekf_rw_step(&b.g, &b.ref, gyr, acc, mag, dt);
    }
    CHECK(b.f.initialized && b.g.initialized);
    fp = b.f, gp = b.g;
    acc[2] = zero / zero;
    fl = sd_ekf_step(&b.f, &b.ref, gyr, acc, mag, dt);
    CHECK_EQ_INT(fl, SD_FLAG_NO_MEAS);
    sd_ekf_predict(&fp, gyr, dt);
    for (i = 0; i < 4; i++)
        CHECK(b.f.q[i] == fp.q[i] && isfinite((double)b.f.q[i]));
    for (i = 0; i < 16; i++)
        CHECK(b.f.P[i] == fp.P[i] && isfinite((double)b.f.P[i]));
    fl = sd_ekf_rw_step(&b.g, &b.ref, gyr, acc, mag, dt);
    CHECK_EQ_INT(fl, SD_FLAG_NO_MEAS);
    sd_ekf_rw_predict(&gp, gyr, dt);
    for (i = 0; i < 7; i++)
        CHECK(b.g.x[i] == gp.x[i] && isfinite((double)b.g.x[i]));
    for (i = 0; i < 49; i++)
        CHECK(b.g.P[i] == gp.P[i] && isfinite((double)b.g.P[i]));
    /* a NaN gyro: attitude held, measurement still used, nothing NaN */
    acc[2] = SD_C(-9.81);
    gyr[1] = zero / zero;
    fl = sd_ekf_step(&b.f, &b.ref, gyr, acc, mag, dt);
    CHECK(fl & SD_FLAG_BAD_GYRO);
    CHECK(!(fl & SD_FLAG_NO_MEAS));
    CHECK(check_quat_finite(b.f.q));
    fl = sd_ekf_rw_step(&b.g, &b.ref, gyr, acc, mag, dt);
    CHECK(fl & SD_FLAG_BAD_GYRO);
    CHECK(check_quat_finite(b.g.x));
    for (i = 0; i < 3; i++)
        CHECK(isfinite((double)b.g.x[4 + i]));
    /* time going backwards: no prediction, flagged */
    gyr[1] = SD_C(0.1);
    fl = sd_ekf_step(&b.f, &b.ref, gyr, acc, mag, -dt);
    CHECK(fl & SD_FLAG_BAD_DT);
    CHECK(check_quat_finite(b.f.q));
}

/* q and -q are one attitude: the update must not care which TRIAD returns. */
static void test_sign_alignment(void)
{
    const sd_real dt = SD_C(0.01);
    filters b;
    truth s = {{1, 0, 0, 0}, 0};
    int k, i;
    filters_init(&b);
    for (k = 0; k < 3000; k++) {
        double w[3];
        sd_real gyr[3], acc[3], mag[3], z[4], zn[4];
        sd_ekf f2;
        sd_ekf_rw g2;
        truth_step(&s, (double)dt, w, truth_rate);
        sensors(&s, w, ZERO3, gyr, acc, mag);
        if (!b.f.initialized) {
            sd_ekf_step(&b.f, &b.ref, gyr, acc, mag, dt);
            sd_ekf_rw_step(&b.g, &b.ref, gyr, acc, mag, dt);
            continue;
        }
        CHECK_EQ_INT(sd_triad(&b.ref, acc, mag, z), SD_OK);
        for (i = 0; i < 4; i++)
            zn[i] = -z[i];
        sd_ekf_predict(&b.f, gyr, dt);
        sd_ekf_rw_predict(&b.g, gyr, dt);
        f2 = b.f, g2 = b.g;
        CHECK_EQ_INT(sd_ekf_update(&b.f, z), 0);
        CHECK_EQ_INT(sd_ekf_update(&f2, zn), 0);
        CHECK_EQ_INT(sd_ekf_rw_update(&b.g, z), 0);
        CHECK_EQ_INT(sd_ekf_rw_update(&g2, zn), 0);
        for (i = 0; i < 4; i++)
            CHECK(b.f.q[i] == f2.q[i]);
        for (i = 0; i < 16; i++)
            CHECK(b.f.P[i] == f2.P[i]);
        for (i = 0; i < 7; i++)
            CHECK(b.g.x[i] == g2.x[i]);
        for (i = 0; i < 49; i++)
            CHECK(b.g.P[i] == g2.P[i]);
    }
    /* the motion crosses w = 0 (TRIAD returns w >= 0, the state does not
     * flip): the estimate stays on the truth */
    CHECK(err_to_truth(b.f.q, &s) < 0.05);
    CHECK(err_to_truth(b.g.x, &s) < 0.05);
}

/* A constant gyro bias is estimated by the augmented filter. */
/* p0_bias, bias_rw (0: the defaults) and a gap of gap_dt seconds at 1 s in
 * (0: none). A bias variance held at its bound (p0_bias above it, or a gap
 * that grows it past it) must stay learnable: capping it once zeroed its
 * correlations every step and the bias froze at 0. */
static void bias_convergence(double p0_bias, double bias_rw, double gap_dt, double tol)
{
    const double bias[3] = {0.02, -0.015, 0.01}; /* rad/s, ~1 deg/s */
    const sd_real dt = SD_C(0.01);
    sd_triad_ref ref;
    sd_ekf_rw g;
    sd_ekf_rw_params pr;
    truth s = {{1, 0, 0, 0}, 0};
    long k;
    int i;
    make_ref(&ref);
    sd_ekf_rw_default_params(&pr);
    if (p0_bias > 0)
        pr.p0_bias = (sd_real)p0_bias;
    for (i = 0; i < 3 && bias_rw > 0; i++)
        pr.bias_rw[i] = (sd_real)bias_rw;
    sd_ekf_rw_init(&g, &pr);
    for (k = 0; k < 60000; k++) { /* 10 min */
        double w[3];
        sd_real gyr[3], acc[3], mag[3];
        truth_step(&s, (double)dt, w, truth_rate);
        sensors(&s, w, bias, gyr, acc, mag);
        sd_ekf_rw_step(&g, &ref, gyr, acc, mag, k == 100 && gap_dt > 0 ? (sd_real)gap_dt : dt);
    }
    for (i = 0; i < 3; i++) {
        if (!(fabs((double)g.x[4 + i] - bias[i]) < tol))
            fprintf(stderr,
                    "  p0_bias %g, K %g, gap %g s: bias[%d] estimated %.5f, true %.5f rad/s\n",
                    p0_bias, bias_rw, gap_dt, i, (double)g.x[4 + i], bias[i]);
        CHECK_NEAR(g.x[4 + i], bias[i], tol);
    }
}

static void test_bias_convergence(void)
{
    bias_convergence(0, 0, 0, 1e-3); /* measured within 4e-4 */
    bias_convergence(2.0, 0, 0, 1e-3);
    bias_convergence(1.0, 5e-3, 0, 3e-3);
    bias_convergence(0, 0, 1e8, 1e-3);
}

/* A drone spinning at 6 rad/s with its magnetometer gone for 5 min at 40 Hz:
 * without measurements the bias uncertainty grows the attitude variance far
 * past meaning (T^2/4 P_bb), and a first-order covariance turn once overflowed
 * float32 into NaN here. P must stay finite and positive, and the attitude
 * come back once the field does. Then an absurd dt and an absurd rate: the
 * sample is flagged, nothing turns NaN. */
static void spin_rate(double t, double w[3])
{
    (void)t;
    w[0] = 0.0;
    w[1] = 0.0;
    w[2] = 6.0;
}

static void test_long_spin_without_mag(int augmented)
{
    const sd_real dt = SD_C(0.025);
    const long N = 40L * 320, gap0 = 80, gap1 = 40L * 300;
    const sd_real *P, *x;
    const int n = filters_n(augmented);
    filters b;
    truth s = {{1, 0, 0, 0}, 0};
    volatile sd_real zero = 0;
    long k, bad = 0;
    filters_init(&b);
    P = filters_P(&b, augmented), x = filters_x(&b, augmented);
    for (k = 0; k < N; k++) {
        double w[3];
        sd_real gyr[3], acc[3], mag[3];
        truth_step(&s, (double)dt, w, spin_rate);
        sensors(&s, w, ZERO3, gyr, acc, mag);
        if (k >= gap0 && k < gap1)
            mag[0] = mag[1] = mag[2] = zero / zero;
        filters_step(&b, augmented, gyr, acc, mag, dt);
        if (!cov_ok(P, n))
            bad++;
        /* the first sample with the field back starts again from TRIAD */
        if (k == gap1 + 1 && augmented)
            CHECK(err_to_truth(x, &s) < 0.05);
    }
    CHECK_EQ_INT(bad, 0);
    /* 20 s after the field is back: on the truth again (TRIAD alone ~0.03) */
    {
        double e = err_to_truth(x, &s);
        if (!(e < 0.05))
            fprintf(stderr, "  %s after the gap: error %.3g rad\n", augmented ? "ekf_rw" : "ekf",
                    e);
        CHECK(e < 0.05);
    }
    {
        /* |w dt| overflows (float 1e60, double 1e400): flagged, nothing moves */
        const sd_real big = TOL(1e200, 1e30);
        const sd_real gyr_big[3] = {big, SD_C(0.0), SD_C(0.0)}, w0[3] = {0, 0, 0};
        sd_real acc[3], mag[3];
        int fl;
        sensors(&s, ZERO3, ZERO3, acc, acc, mag);
        mag[0] = mag[1] = mag[2] = zero / zero; /* tilt only */
        fl = filters_step(&b, augmented, w0, acc, mag, SD_C(3e21));
        CHECK(fl & SD_FLAG_NO_MAG);
        fl = filters_step(&b, augmented, gyr_big, acc, mag, big);
        CHECK(fl & SD_FLAG_BAD_GYRO);
        CHECK(all_finite(x, n));
        CHECK(cov_ok(P, n));
    }
}

/* r = inf: that component of the measurement is ignored. In the navigation
 * frame an infinite r_z ignores heading, and infinite r_x..r_z ignore the
 * attitude; r = 1e6 all but ignores it. With the field turned 90 degrees
 * about the vertical after the start (TRIAD then reports pure heading), the
 * ignored axes must not move: no pull, and no restart from the measurement
 * once their variances reach the ceiling; P stays bounded, finite and
 * positive. */
static void test_ignored_axes(int augmented)
{
    const sd_real inf = SD_C(1.0) / (volatile sd_real)0, rr = SD_PAPER_MEAS_VAR;
    const sd_real r_sets[3][4] = {{rr, rr, rr, inf}, {rr, inf, inf, inf}, {rr, 1e6, 1e6, 1e6}};
    const double M_TURNED[3] = {1.2, 19.5, 45.0}; /* M_NED turned 90 deg about down */
    const sd_real dt = SD_C(0.025);
    const long N = 40L * 600;
    int set;
    for (set = 0; set < 3; set++) {
        filters b;
        sd_ekf_params pe;
        sd_ekf_rw_params pr;
        truth s = {{1, 0, 0, 0}, 0};
        const sd_real *P, *x;
        const int n = filters_n(augmented);
        double worst = 0;
        long k, bad = 0;
        int i;
        filters_init(&b);
        sd_ekf_default_params(&pe);
        sd_ekf_rw_default_params(&pr);
        for (i = 0; i < 4; i++)
            pe.meas_var[i] = pr.meas_var[i] = r_sets[set][i];
        /* a gyro trusted little, so the ignored axes reach the ceiling in
         * under a minute (with the paper's noise it would take years) */
        for (i = 0; i < 3; i++)
            pe.gyr_noise[i] = pr.gyr_noise[i] = SD_C(0.3);
        sd_ekf_init(&b.f, &pe);
        sd_ekf_rw_init(&b.g, &pr);
        P = filters_P(&b, augmented), x = filters_x(&b, augmented);
        for (k = 0; k < N; k++) {
            double w[3];
            sd_real gyr[3], acc[3], mag[3];
            truth_step(&s, (double)dt, w, truth_rate);
            sensors(&s, w, ZERO3, gyr, acc, mag);
            if (k > 0)
                truth_body_vec(s.q, M_TURNED, 0.5, mag);
            filters_step(&b, augmented, gyr, acc, mag, dt);
            if (!cov_ok(P, n) || !exactly_symmetric(P, n) || P[n + 1] > 1 || P[2 * n + 2] > 1 ||
                P[3 * n + 3] > 1)
                bad++;
            if (err_to_truth(x, &s) > worst)
                worst = err_to_truth(x, &s);
        }
        CHECK_EQ_INT(bad, 0);
        /* the gyro alone for 10 min (0.003 rad/s noise per sample): a few
         * degrees at most; a pull or a restart toward the turned field: 90 */
        if (!(worst < 0.2))
            fprintf(stderr, "  %s, r set %d: worst error %.3g rad\n", augmented ? "ekf_rw" : "ekf",
                    set, worst);
        CHECK(worst < 0.2);
    }
}

/* A gap of absurd length (a logger paused for days, a corrupted time stamp)
 * followed by a measurement: the variances are bounded before the update,
 * so it neither loses P to round-off nor turns it NaN, and the filter is
 * back on the truth once normal samples come. */
static void test_absurd_gap_then_measurement(int augmented)
{
    const sd_real dts[3] = {SD_C(1e5), SD_C(1e6), TOL(1e25, 1e30)};
    const sd_real dt = SD_C(0.025);
    int g;
    for (g = 0; g < 3; g++) {
        filters b;
        truth s = {{1, 0, 0, 0}, 0};
        const sd_real *P, *x;
        const int n = filters_n(augmented);
        long k, bad = 0;
        filters_init(&b);
        P = filters_P(&b, augmented), x = filters_x(&b, augmented);
        for (k = 0; k < 40L * 30; k++) {
            double w[3];
            sd_real gyr[3], acc[3], mag[3];
            truth_step(&s, (double)dt, w, truth_rate);
            sensors(&s, w, ZERO3, gyr, acc, mag);
            filters_step(&b, augmented, gyr, acc, mag, k == 200 ? dts[g] : dt);
            if (!all_finite(x, n) || !cov_ok(P, n))
                bad++;
        }
        CHECK_EQ_INT(bad, 0);
        {
            const double e = err_to_truth(x, &s);
            if (!(e < 0.05))
                fprintf(stderr, "  %s after a gap of %g s: error %.3g rad\n",
                        augmented ? "ekf_rw" : "ekf", (double)dts[g], e);
            CHECK(e < 0.05);
        }
    }
}

/* ---- faults: gyro outage, no magnetometer, bad parameters ---- */

/* angle between the body "down" of q and of the truth: the tilt error */
static double tilt_err(const sd_real q[4], const truth *s)
{
    const sd_real g[3] = {0, 0, 1};
    sd_real t[4], c[4], a[3], b[3];
    double d;
    int i;
    for (i = 0; i < 4; i++)
        t[i] = (sd_real)s->q[i];
    sd_quat_conj(q, c);
    sd_quat_rotate(c, g, a);
    sd_quat_conj(t, c);
    sd_quat_rotate(c, g, b);
    d = (double)(a[0] * b[0] + a[1] * b[1] + a[2] * b[2]);
    return acos(d > 1 ? 1 : d < -1 ? -1 : d);
}

/* 30 s of motion at 50 Hz, the gyro NaN for 10 s, then 10 s more: held
 * attitude with P grown by gap_noise, so the filter is not overconfident at
 * the end of the outage (the error within 3 sigma of its own P) and within
 * 3 deg of the truth from 5 s after the gyro's return on. gap_noise = 0 (the
 * old behaviour, P shrinking with no process noise) fails both: the same
 * run is checked to stay far off, so this test kills that mutant (also tried
 * in the code: qgap forced to 0 in sd_kf_predict). */
static double gyro_outage_run(int augmented, sd_real gap_noise, double *sigma_ratio)
{
    const sd_real dt = SD_C(0.02);
    const long N = 50L * 50, gap0 = 50L * 30, gap1 = 50L * 40;
    sd_ekf_params p;
    filters b;
    truth s = {{1, 0, 0, 0}, 0};
    const sd_real *P, *x;
    const int n = filters_n(augmented);
    volatile sd_real zero = 0;
    double worst = 0;
    long k;
    filters_init(&b);
    sd_ekf_default_params(&p);
    p.gap_noise = gap_noise;
    CHECK_EQ_INT(sd_ekf_init(&b.f, &p), SD_OK);
    CHECK_EQ_INT(sd_ekf_rw_init(&b.g, &p), SD_OK);
    P = filters_P(&b, augmented), x = filters_x(&b, augmented);
    for (k = 0; k < N; k++) {
        double w[3];
        sd_real gyr[3], acc[3], mag[3];
        int fl;
        truth_step(&s, (double)dt, w, truth_rate);
        sensors(&s, w, ZERO3, gyr, acc, mag);
        if (k >= gap0 && k < gap1)
            gyr[0] = gyr[1] = gyr[2] = zero / zero;
        fl = filters_step(&b, augmented, gyr, acc, mag, dt);
        if (k >= gap0 && k < gap1)
            CHECK(fl & SD_FLAG_BAD_GYRO);
        if (k == gap1 - 1) {
            /* attitude sigma per axis: 2 sqrt(P_vv) (e_v is half the angle) */
            const double var = (double)(P[n + 1] + P[2 * n + 2] + P[3 * n + 3]);
            *sigma_ratio = err_to_truth(x, &s) / (2.0 * sqrt(var / 3.0));
        }
        if (k >= gap1 + 50L * 5 && err_to_truth(x, &s) > worst)
            worst = err_to_truth(x, &s);
        if (!cov_ok(P, n) || !all_finite(x, n))
            CHECK(0);
    }
    return worst;
}

static void test_gyro_outage(int augmented)
{
    const double deg = 3.14159265358979 / 180;
    double ratio = 0, ratio0 = 0, worst = gyro_outage_run(augmented, SD_C(1.0), &ratio);
    double worst0 = gyro_outage_run(augmented, SD_C(0.0), &ratio0);
    if (!(worst < 3 * deg) || !(ratio < 3))
        fprintf(stderr, "  %s gyro outage: worst %.2f deg after 5 s, error/sigma %.2f\n",
                augmented ? "ekf_rw" : "ekf", worst / deg, ratio);
    CHECK(worst < 3 * deg);
    CHECK(ratio < 3);
    /* the mutant: no P growth while the gyro is out */
    CHECK(worst0 > 3 * deg || ratio0 > 3);
}

/* No magnetometer from power-on (NULL, or NaN every sample: the same run):
 * the first sample initialises from gravity at yaw 0, every sample is a
 * tilt-only update flagged SD_FLAG_NO_MAG, the tilt stays within 1 deg RMS,
 * nothing is NaN, the heading variance stays at its bound (unknown), and the
 * filter's heading comes from the gyro alone. A field appearing later then
 * restarts the heading from TRIAD. A finite r_z in the tilt-only update
 * (the heading variance then shrinking with nothing measured) fails the
 * heading-variance check: tried, killed. */
static void test_no_mag(int augmented)
{
    const double deg = 3.14159265358979 / 180;
    const sd_real dt = SD_C(0.02);
    const long N = 50L * 60, field_at = 50L * 40;
    filters b, c;
    truth s = {{0.9, 0.3, -0.3, 0.1}, 0};
    const int n = filters_n(augmented);
    const sd_real *P, *x, *xc;
    volatile sd_real zero = 0;
    double sum = 0, nn = 0;
    long k, cnt = 0;
    int i;
    for (i = 0; i < 4; i++)
        nn += s.q[i] * s.q[i];
    for (i = 0; i < 4; i++)
        s.q[i] /= sqrt(nn);
    filters_init(&b);
    filters_init(&c);
    P = filters_P(&b, augmented), x = filters_x(&b, augmented), xc = filters_x(&c, augmented);
    for (k = 0; k < N; k++) {
        double w[3];
        sd_real gyr[3], acc[3], mag[3], nanmag[3];
        int fl, flc;
        truth_step(&s, (double)dt, w, truth_rate);
        sensors(&s, w, ZERO3, gyr, acc, mag);
        nanmag[0] = nanmag[1] = nanmag[2] = zero / zero;
        fl = filters_step(&b, augmented, gyr, acc, k < field_at ? 0 : mag, dt);
        flc = filters_step(&c, augmented, gyr, acc, nanmag, dt);
        if (k < field_at) {
            CHECK_EQ_INT(fl, SD_FLAG_NO_MAG);
            CHECK_EQ_INT(flc, fl);
            for (i = 0; i < n; i++)
                CHECK(x[i] == xc[i]);
            CHECK(P[3 * n + 3] >= SD_C(0.5));
            sum += tilt_err(x, &s) * tilt_err(x, &s);
            cnt++;
        } else {
            CHECK_EQ_INT(fl, 0);
        }
        if (k == 0) {
            sd_real r, p, y;
            sd_quat_to_euler(x, &r, &p, &y);
            CHECK_NEAR(y, 0.0, TOL(1e-6, 1e-4));
        }
        CHECK(all_finite(x, n) && cov_ok(P, n));
    }
    {
        const double rms = sqrt(sum / (double)cnt);
        if (!(rms < 1 * deg))
            fprintf(stderr, "  %s without mag: tilt RMS %.2f deg\n", augmented ? "ekf_rw" : "ekf",
                    rms / deg);
        CHECK(rms < 1 * deg);
    }
    /* 20 s after the field appeared: heading restarted from TRIAD */
    CHECK(err_to_truth(x, &s) < 0.05);
}

/* Parameters out of range are refused at init (SD_ERR_ARG) and the filter
 * then never produces an attitude; the defaults and r = inf are accepted. */
static void test_bad_params(void)
{
    const sd_real inf = SD_C(1.0) / (volatile sd_real)0;
    sd_triad_ref ref;
    sd_ekf_params p;
    sd_ekf f;
    sd_ekf_rw g;
    const sd_real gyr[3] = {0, 0, 0}, acc[3] = {0, 0, SD_C(-9.81)}, mag[3] = {20, 0, 45};
    int c;
    make_ref(&ref);
    for (c = 0; c < 9; c++) {
        sd_ekf_default_params(&p);
        switch (c) {
        case 1:
            p.meas_var[0] = p.meas_var[1] = p.meas_var[2] = p.meas_var[3] = 0;
            break;
        case 2:
            p.meas_var[2] = -1;
            break;
        case 3:
            p.p0 = SD_C(-0.01);
            break;
        case 4:
            p.p0 = 0;
            break;
        case 5:
            p.gyr_noise[1] = zero_div_nan();
            break;
        case 6:
            p.gap_noise = -1;
            break;
        case 7:
            p.p0_bias = -1;
            break; /* ekf ignores it, ekf_rw refuses */
        case 8:
            p.meas_var[3] = inf;
            break;
        default:
            break;
        }
        CHECK_EQ_INT(sd_ekf_init(&f, &p), c == 0 || c >= 7 ? SD_OK : SD_ERR_ARG);
        CHECK_EQ_INT(sd_ekf_rw_init(&g, &p), c == 0 || c == 8 ? SD_OK : SD_ERR_ARG);
        if (c >= 1 && c <= 6) {
            CHECK_EQ_INT(sd_ekf_step(&f, &ref, gyr, acc, mag, SD_C(0.02)),
                         SD_FLAG_NOT_INIT | SD_FLAG_REJECTED);
            CHECK_EQ_INT(f.initialized, 0);
        }
    }
}

int main(void)
{
    test_covariance_long(0);
    test_covariance_long(1);
    test_beats_triad();
    test_nan_acc();
    test_sign_alignment();
    test_bias_convergence();
    test_long_spin_without_mag(0);
    test_long_spin_without_mag(1);
    test_ignored_axes(0);
    test_ignored_axes(1);
    test_absurd_gap_then_measurement(0);
    test_absurd_gap_then_measurement(1);
    test_gyro_outage(0);
    test_gyro_outage(1);
    test_no_mag(0);
    test_no_mag(1);
    test_bad_params();
    return check_done("test_ekf");
}
