/* Attitude kinematics (paper eq. 1) against the closed form: for a constant
 * body rate w the exact solution is q(t) = q0 (x) exp([0, w t / 2]). */
#include "check.h"
#include "truth.h"
#include "sd_batch.h"
#include "sd_kinematics.h"
#include "sd_quat.h"

/* q0 (x) exp([0, w T / 2]) in double */
static void closed_form(const sd_real q0[4], const double w[3], double T, sd_real out[4])
{
    double n = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    double a = 0.5 * n * T, s = n > 0 ? sin(a) / n : 0.5 * T, d[4], q[4];
    int i;
    d[0] = cos(a), d[1] = s * w[0], d[2] = s * w[1], d[3] = s * w[2];
    for (i = 0; i < 4; i++)
        q[i] = q0[i];
    out[0] = (sd_real)(q[0] * d[0] - q[1] * d[1] - q[2] * d[2] - q[3] * d[3]);
    out[1] = (sd_real)(q[0] * d[1] + q[1] * d[0] + q[2] * d[3] - q[3] * d[2]);
    out[2] = (sd_real)(q[0] * d[2] - q[1] * d[3] + q[2] * d[0] + q[3] * d[1]);
    out[3] = (sd_real)(q[0] * d[3] + q[1] * d[2] - q[2] * d[1] + q[3] * d[0]);
}

static void rand_quat(sd_real q[4])
{
    int i;
    for (i = 0; i < 4; i++)
        q[i] = (sd_real)check_normal();
    sd_quat_normalize(q);
}

static void test_long_constant_rate(void)
{
    /* 100 s at 100 Hz, ~1 rad/s about a skew axis: 10^4 steps, ~16 turns */
    const double w[3] = {0.3, -0.5, 0.8};
    const sd_real wr[3] = {(sd_real)w[0], (sd_real)w[1], (sd_real)w[2]};
    const sd_real dt = SD_C(0.01);
    sd_real q[4], q0[4], ref[4];
    int k;
    rand_quat(q0);
    for (k = 0; k < 4; k++)
        q[k] = q0[k];
    for (k = 1; k <= 10000; k++) {
        sd_kin_step(q, wr, dt);
        if (k % 2500 == 0) {
            closed_form(q0, w, (double)dt * k, ref);
            CHECK(check_quat_angle(q, ref) <= TOL(1e-12, 2e-4));
            CHECK_NEAR(q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3], 1.0,
                       TOL(1e-14, 1e-6));
        }
    }
    /* the rate's sign matters: body rates compose on the right (q (x) dq) */
    {
        sd_real q1[4], qa[4];
        const double wneg[3] = {-w[0], -w[1], -w[2]};
        for (k = 0; k < 4; k++)
            q1[k] = q0[k];
        sd_kin_step(q1, wr, SD_C(0.5));
        closed_form(q0, w, 0.5, ref);
        CHECK(check_quat_angle(q1, ref) <= TOL(1e-14, 1e-6));
        closed_form(q0, wneg, 0.5, qa);
        CHECK(check_quat_angle(q1, qa) > 0.5); /* 2 * 0.5 rad apart */
    }
}

static void test_small_steps_equal_big_one(void)
{
    int trial, k;
    for (trial = 0; trial < 50; trial++) {
        sd_real q0[4], qs[4], qb[4], w[3];
        sd_real dt = (sd_real)(0.001 + 0.02 * check_uniform());
        int n = 1 + (int)(500 * check_uniform());
        for (k = 0; k < 3; k++)
            w[k] = (sd_real)(3.0 * check_normal());
        rand_quat(q0);
        for (k = 0; k < 4; k++)
            qs[k] = qb[k] = q0[k];
        for (k = 0; k < n; k++)
            sd_kin_step(qs, w, dt);
        sd_kin_step(qb, w, dt * (sd_real)n);
        CHECK(check_quat_angle(qs, qb) <= TOL(1e-12, 5e-5));
    }
}

static void test_tiny_rates(void)
{
    /* rates straddling the series branch (|w| dt / 2 = 1e-4) and far below */
    const double mags[9] = {0.0, 1e-12, 1e-9, 1e-6, 1.9e-2, 1.99999e-2, 2.00001e-2, 2.1e-2, 1e-1};
    const double axis[3] = {0.48, -0.6, 0.64};
    int i, k;
    for (i = 0; i < 9; i++) {
        double w[3];
        sd_real wr[3], q0[4], q[4], ref[4];
        for (k = 0; k < 3; k++) {
            w[k] = mags[i] * axis[k];
            wr[k] = (sd_real)w[k];
        }
        rand_quat(q0);
        for (k = 0; k < 4; k++)
            q[k] = q0[k];
        sd_kin_step(q, wr, SD_C(0.01));
        closed_form(q0, w, 0.01, ref);
        CHECK(check_quat_finite(q));
        /* the increment itself, relative to the rotation it encodes */
        CHECK(check_quat_angle(q, ref) <= TOL(1e-15, 2e-7) + 1e-6 * mags[i] * 0.01);
        /* and 10^5 steps of a tiny rate accumulate, not vanish */
        if (mags[i] > 0 && mags[i] < 1e-3) {
            sd_real wb[3] = {0, 0, (sd_real)1e-4};
            const double wbd[3] = {0, 0, (double)wb[2]};
            for (k = 0; k < 4; k++)
                q[k] = q0[k];
            for (k = 0; k < 100000; k++)
                sd_kin_step(q, wb, SD_C(0.01));
            closed_form(q0, wbd, 1000.0, ref); /* 0.1 rad in total */
            /* float: 5e-7 rad increments are ~8 ulp of q, so ~2% of the 0.1 rad is lost
             * to rounding (measured 1-2.3e-3 rad); double keeps it all */
            CHECK_NEAR(check_quat_angle(q, ref), 0.0, TOL(1e-11, 5e-3));
        }
    }
    /* zero rate: unchanged */
    {
        sd_real q[4] = {0.5f, 0.5f, -0.5f, 0.5f}, w[3] = {0, 0, 0};
        sd_kin_step(q, w, SD_C(0.01));
        CHECK_NEAR(q[0], 0.5, TOL(1e-16, 1e-7));
        CHECK_NEAR(q[2], -0.5, TOL(1e-16, 1e-7));
    }
}

static void test_transition_and_xi(void)
{
    int trial, i, j;
    for (trial = 0; trial < 200; trial++) {
        sd_real q[4], w[3], A[16], qa[4], qk[4], Xi[12], p[4], Om[4];
        sd_real dt = (sd_real)(0.5 * check_uniform());
        rand_quat(q);
        for (i = 0; i < 3; i++)
            w[i] = (sd_real)(2.0 * check_normal());
        /* A q == q (x) exp([0, w dt/2]) (kin_step also renormalises) */
        sd_kin_transition(w, dt, A);
        for (i = 0; i < 4; i++) {
            qa[i] = 0;
            for (j = 0; j < 4; j++)
                qa[i] += A[4 * i + j] * q[j];
        }
        for (i = 0; i < 4; i++)
            qk[i] = q[i];
        sd_kin_step(qk, w, dt);
        for (i = 0; i < 4; i++)
            CHECK_NEAR(qa[i], qk[i], TOL(1e-14, 1e-6));
        /* A is orthogonal: exp of a skew matrix */
        for (i = 0; i < 4; i++)
            for (j = 0; j < 4; j++) {
                double d = 0;
                int k;
                for (k = 0; k < 4; k++)
                    d += (double)A[4 * k + i] * A[4 * k + j];
                CHECK_NEAR(d, i == j ? 1.0 : 0.0, TOL(1e-14, 1e-6));
            }
        /* Xi(q) w == q (x) [0, w] (= Omega(w) q) */
        sd_kin_xi(q, Xi);
        p[0] = 0, p[1] = w[0], p[2] = w[1], p[3] = w[2];
        sd_quat_mul(q, p, Om);
        for (i = 0; i < 4; i++)
            CHECK_NEAR(Xi[3 * i] * w[0] + Xi[3 * i + 1] * w[1] + Xi[3 * i + 2] * w[2], Om[i],
                       TOL(1e-14, 1e-5));
    }
}

/* The batch gyro estimator: starts at the first usable TRIAD, holds on bad
 * gyro or time, flags both. */
static void test_batch_gyro(void)
{
    enum { N = 6 };
    sd_triad_ref ref;
    sd_real t[N] = {SD_C(0.0), SD_C(0.01), SD_C(0.02), SD_C(0.03), SD_C(0.03), SD_C(0.05)};
    sd_real gyr[N * 3] = {0}, acc[N * 3], mag[N * 3], q[N * 4];
    unsigned char fl[N];
    volatile sd_real zero = 0;
    int k;
    truth_level_samples(&ref, N, acc, mag);
    for (k = 0; k < N; k++)
        gyr[3 * k + 2] = 1;   /* 1 rad/s yaw */
    acc[0] = zero / zero;     /* sample 0 unusable: no attitude yet */
    gyr[3 * 3] = zero / zero; /* sample 3: bad gyro */
    /* sample 4: dt = 0 */
    sd_batch_gyro(&ref, NULL, 0, N, t, gyr, acc, mag, q, fl);
    CHECK(fl[0] & SD_FLAG_NOT_INIT);
    CHECK(q[0] != q[0]);
    CHECK_EQ_INT(fl[1], 0);
    CHECK_NEAR(q[4], 1.0, TOL(1e-12, 1e-6)); /* initialised from TRIAD = identity */
    CHECK_EQ_INT(fl[2], 0);
    CHECK_NEAR(q[8 + 3], sin(0.005), TOL(1e-12, 1e-6));
    CHECK(fl[3] & SD_FLAG_BAD_GYRO);
    CHECK(fl[4] & SD_FLAG_BAD_DT);
    for (k = 0; k < 4; k++) {
        CHECK(q[12 + k] == q[8 + k]);
        CHECK(q[16 + k] == q[8 + k]);
    }
    CHECK_EQ_INT(fl[5], 0);
    CHECK_NEAR(q[20 + 3], sin(0.015), TOL(1e-12, 1e-6)); /* 0.02 s more at 1 rad/s */
    /* from an explicit initial condition (the paper's Fig. 3 "from zero"):
     * sample 0 has no previous sample, which is not a bad time step */
    {
        sd_real q0[4] = {1, 0, 0, 0};
        sd_batch_gyro(&ref, q0, 0, N, t, gyr, acc, mag, q, fl);
        CHECK_EQ_INT(fl[0], 0);
        CHECK_NEAR(q[0], 1.0, 0.0);
    }
}

int main(void)
{
    test_long_constant_rate();
    test_small_steps_equal_big_one();
    test_tiny_rates();
    test_transition_and_xi();
    test_batch_gyro();
    return check_done("test_kinematics");
}
