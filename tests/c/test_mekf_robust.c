/* The multiplicative EKF under the starts and outages recordings really have:
 * 6D (no magnetometer) from gravity alone, a start in motion with the first
 * accelerometer samples corrupted, a 10 s gyro outage during motion, a gap
 * of minutes, and every parameter validated at init. Times to re-converge
 * are measured here and quoted in docs/filters.md. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "check.h"
#include "truth.h"
#include "sd_mekf.h"
#include "sd_quat.h"

/* table-top motion: 30 s at rest, then turns about the vertical with a little
 * tilt (body z stays within ~10 deg of the vertical: the vertical bias is seen
 * by the magnetometer only, as on a cart or a slowly carried phone) */
static void rate_flat(double t, double w[3])
{
    double on = t >= 30.0 ? 1.0 : 0.0;
    w[0] = on * 0.05 * sin(0.5 * t);
    w[1] = on * 0.05 * sin(0.7 * t + 1.0);
    w[2] = on * (0.6 * sin(0.2 * t) + 0.3 * sin(0.9 * t + 2.0));
}

/* motion from t = 0 (no initial rest) */
static void rate_moving(double t, double w[3])
{
    w[0] = 0.6 * sin(0.31 * t) + 0.3 * sin(1.7 * t + 1.0);
    w[1] = 0.5 * sin(0.23 * t + 2.0) + 0.2 * sin(2.3 * t);
    w[2] = 0.7 * sin(0.17 * t + 0.5) + 0.3 * sin(1.1 * t + 3.0) + 0.2;
}

static double tilt_err(const double qt[4], const sd_real qe[4])
{
    double qi[4] = {qe[0], -qe[1], -qe[2], -qe[3]}, e[4];
    truth_qmul(qt, qi, e);
    return 2.0 * acos(fmin(1.0, sqrt(e[0] * e[0] + e[3] * e[3])));
}

static double total_err(const double qt[4], const sd_real qe[4])
{
    sd_real q[4];
    int i;
    for (i = 0; i < 4; i++)
        q[i] = (sd_real)qt[i];
    return check_quat_angle(q, qe);
}

typedef struct {
    int no_mag;                      /* every magnetometer sample NaN */
    double acc_bad_to;               /* s: a 4 m/s^2 lateral acceleration until then */
    double gyr_out_from, gyr_out_to; /* s: gyro NaN */
    double gap_at, gap_len;          /* s: no samples at all */
    double gyr_hold;                 /* parameter override when > 0 */
    double bias_step_at;             /* s: from then on every gyro axis biased more */
    double bias_step;                /* deg/s of that step */
    int flat;                        /* rate_flat from a level start instead of rate_moving */
} scen;

typedef struct {
    double conv_t;    /* s after the disturbance ends until the error stays below 2 deg */
    double conv_tilt; /* the same for the tilt alone, below 1 deg */
    double tilt_rms_end, total_rms_end; /* last 30 s */
    double total_rms_after;             /* from t_end to the end */
    double P_tilt_after_out;            /* P_xx at the end of the gyro outage */
    int finite, flags_or, not_init_after_first;
} res;

static const double DEG = 3.14159265358979323846 / 180.0;

static res run(const scen *sc, double T)
{
    const double bias[3] = {0.01, -0.02, 0.015}, dt = 0.01;
    const double f_nav[3] = {0, 0, -9.81}, m_nav[3] = {19.5, -1.2, 45.0};
    double w[3], t_end, last_bad = -1.0, last_bad_tilt = -1.0, s_t = 0.0, s_a = 0.0;
    sd_real mref[3] = {19.5f, -1.2f, 45.0f};
    truth tr = {{0.6, 0.5, -0.3, 0.55}, 0.0};
    const double step = sc->bias_step * DEG;
    const truth_rate_fn rate = sc->flat ? rate_flat : rate_moving;
    double s_after = 0.0;
    int n_after = 0;
    sd_mekf f;
    sd_mekf_params p;
    res o;
    int k = 0, i, n_end = 0;
    double n = sqrt(0.36 + 0.25 + 0.09 + 0.3025);
    if (sc->flat) { /* level, heading 40 deg */
        tr.q[0] = cos(0.35), tr.q[1] = tr.q[2] = 0.0, tr.q[3] = sin(0.35);
        n = 1.0;
    }
    for (i = 0; i < 4; i++)
        tr.q[i] /= n;
    memset(&o, 0, sizeof o);
    o.finite = 1;
    sd_mekf_default_params(&p);
    p.latency = SD_C(0.0);
    p.sample_delay = SD_C(0.5); /* truth_step integrates the mid-step rate: a mean sample */
    if (getenv("MEKF_BIAS_RW"))
        p.bias_rw = (sd_real)atof(getenv("MEKF_BIAS_RW"));
    if (getenv("MEKF_HEAD_RW"))
        p.head_rw = (sd_real)atof(getenv("MEKF_HEAD_RW"));
    if (getenv("MEKF_LP_TAU"))
        p.acc_lp_tau = (sd_real)atof(getenv("MEKF_LP_TAU"));
    if (getenv("MEKF_DRIFT_TIME"))
        p.drift_time = (sd_real)atof(getenv("MEKF_DRIFT_TIME"));
    if (getenv("MEKF_ACC_TAU"))
        p.acc_tau = (sd_real)atof(getenv("MEKF_ACC_TAU"));
    if (sc->gyr_hold > 0)
        p.gyr_hold = (sd_real)sc->gyr_hold;
    CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, -1), SD_OK);
    /* the disturbance under test ends at t_end; convergence is timed from it */
    t_end = sc->acc_bad_to;
    if (sc->gyr_out_to > t_end)
        t_end = sc->gyr_out_to;
    if (sc->gap_len > 0)
        t_end = sc->gap_at + sc->gap_len;
    if (sc->bias_step_at > 0)
        t_end = sc->bias_step_at;
    while (tr.t < T) {
        sd_real g[3], a[3], m[3], dts;
        double t0 = tr.t, e;
        int fl;
        if (sc->gap_len > 0 && t0 >= sc->gap_at && t0 < sc->gap_at + dt) /* stream stops */
            while (tr.t - t0 < sc->gap_len)
                truth_step(&tr, dt, w, rate);
        truth_step(&tr, dt, w, rate);
        dts = (sd_real)(tr.t - t0);
        for (i = 0; i < 3; i++)
            g[i] = (sd_real)(w[i] + bias[i] + 0.002 * check_normal() +
                             (sc->bias_step_at > 0 && tr.t >= sc->bias_step_at ? step : 0.0));
        truth_body_vec(tr.q, f_nav, 0.02, a);
        truth_body_vec(tr.q, m_nav, 0.3, m);
        if (tr.t < sc->acc_bad_to) { /* motion acceleration along body x */
            a[0] += SD_C(4.0);
        }
        if (sc->no_mag)
            m[0] = m[1] = m[2] = (sd_real)NAN;
        if (tr.t >= sc->gyr_out_from && tr.t < sc->gyr_out_to)
            g[0] = g[1] = g[2] = (sd_real)NAN;
        fl = sd_mekf_step(&f, g, a, m, k == 0 ? SD_C(0.0) : dts);
        o.flags_or |= fl;
        if (k > 0 && (fl & SD_FLAG_NOT_INIT))
            o.not_init_after_first = 1;
        if (!check_quat_finite(f.q_out))
            o.finite = 0;
        if (sc->gyr_out_to > 0 && tr.t < sc->gyr_out_to)
            o.P_tilt_after_out = (double)f.P[0];
        e = sc->no_mag ? tilt_err(tr.q, f.q_out) : total_err(tr.q, f.q_out);
        if (e > 2.0 * DEG)
            last_bad = tr.t;
        if (tilt_err(tr.q, f.q_out) > 1.0 * DEG)
            last_bad_tilt = tr.t;
        if (tr.t >= t_end) {
            double ea = total_err(tr.q, f.q_out);
            s_after += ea * ea;
            n_after++;
        }
        if (tr.t > T - 30.0) {
            double et = tilt_err(tr.q, f.q_out), ea = total_err(tr.q, f.q_out);
            s_t += et * et;
            s_a += ea * ea;
            n_end++;
        }
        k++;
    }
    o.conv_t = last_bad - t_end;
    o.conv_tilt = last_bad_tilt - t_end;
    if (getenv("MEKF_TEST_VERBOSE"))
        printf("bias %.4f %.4f %.4f  P_bb %.3g\n", (double)f.b[0], (double)f.b[1], (double)f.b[2],
               (double)f.P[21]);
    o.tilt_rms_end = sqrt(s_t / n_end);
    o.total_rms_end = sqrt(s_a / n_end);
    o.total_rms_after = sqrt(s_after / (n_after > 0 ? n_after : 1));
    if (getenv("MEKF_TEST_VERBOSE"))
        printf("conv_t %.2f s (tilt %.2f s), tilt %.3f deg, total %.3f deg (last 30 s), %.3f deg "
               "(after), P_tilt %.3g\n",
               o.conv_t, o.conv_tilt, o.tilt_rms_end / DEG, o.total_rms_end / DEG,
               o.total_rms_after / DEG, o.P_tilt_after_out);
    return o;
}

/* the bias steps' size, deg/s: MEKF_STEP overrides it (bench/tune_drift_time.py) */
static double env_step(double def)
{
    const char *s = getenv("MEKF_STEP");
    return s ? atof(s) : def;
}

int main(void)
{
    scen base;
    res o;
    memset(&base, 0, sizeof base);

    /* 6D: started from gravity alone, tilt right, flagged, never NaN */
    {
        scen sc = base;
        sc.no_mag = 1;
        o = run(&sc, 120.0);
        CHECK(o.finite);
        CHECK(!o.not_init_after_first);
        CHECK(o.flags_or & SD_FLAG_NO_MAG);
        CHECK(!(o.flags_or & SD_FLAG_NO_MEAS)); /* the tilt update ran every step */
        CHECK(o.tilt_rms_end < 0.5 * DEG);
    }

    /* wrong start: in motion, the first 0.5 s of acc carry 4 m/s^2 (a 22 deg
     * tilt if trusted), against the same start without it. Measured (double):
     * tilt below 1 deg after 22.5 s, clean start 18.2 s (both limited by
     * learning the unknown 0.6-1.1 deg/s biases in motion); total below 2 deg
     * after 22.7 s (the heading: the start's mean of the field's headings
     * weighted by the tilt certainty; with a plain dt/t mean 46.2 s, without
     * the tilt's share v^2 (P_xx + P_yy) in the weights 37.2 s: the
     * conv_t < 30 check fails in both (tried)). Trusting the first sample (the
     * low-pass started on it, no plain mean) fails the total checks: 110 s,
     * 1.45 deg (tried). */
    {
        scen sc = base;
        res clean;
        clean = run(&sc, 150.0);
        sc.acc_bad_to = 0.5;
        o = run(&sc, 150.0);
        CHECK(o.finite);
        CHECK(o.conv_tilt < clean.conv_tilt + 6.0);
        CHECK(o.conv_tilt < 30.0);
        CHECK(o.conv_t < 30.0); /* heading as a plain dt/t mean over the start: 46.2 s (tried) */
        CHECK(o.total_rms_end < 1.0 * DEG);
    }

    /* 10 s gyro outage in motion: attitude held, P grown by (gyr_hold t)^2,
     * re-converged within seconds after. With gyr_hold -> 1e-6 (P not grown)
     * the filter trusts the held attitude and this check fails (tried). */
    {
        scen sc = base;
        sc.gyr_out_from = 40.0;
        sc.gyr_out_to = 50.0;
        o = run(&sc, 100.0);
        CHECK(o.finite);
        CHECK(o.flags_or & SD_FLAG_BAD_GYRO);
        CHECK(o.P_tilt_after_out > 1.0); /* (1 rad/s x 10 s)^2 capped at pi^2 */
        CHECK(o.conv_t < 10.0);
        CHECK(o.total_rms_end < 1.0 * DEG);
    }

    /* a gap of three minutes: clean restart, bias and field kept */
    {
        scen sc = base;
        sc.gap_at = 30.0;
        sc.gap_len = 180.0;
        o = run(&sc, 300.0);
        CHECK(o.finite);
        CHECK(o.flags_or & SD_FLAG_BAD_DT);
        CHECK(o.conv_t < 10.0);
        CHECK(o.total_rms_end < 1.0 * DEG);
    }

    /* gyro bias step of 1 deg/s on every axis at 90 s, in motion (no rest):
     * the heading drifts from the field until the persistent heading
     * innovation grows the heading and vertical bias variances and the field
     * pulls both in. Measured (double, float alike): below 2 deg 58 s after
     * the step (tilt below 1 deg after 54 s), 0.32 deg total over the last
     * 30 s; with drift_time 0 108 s and 1.07 deg, and both checks fail. */
    {
        scen sc = base;
        sc.bias_step_at = 90.0;
        sc.bias_step = env_step(1.0);
        o = run(&sc, 230.0);
        CHECK(o.finite);
        CHECK(o.conv_t < 80.0);
        CHECK(o.total_rms_end < 0.6 * DEG);
    }

    /* the same step after 30 s at rest, at the start of table-top motion: the
     * vertical bias is seen by the magnetometer alone, and the rest left its
     * variance tiny. Measured: below 2 deg 28 s after the step, 0.15 deg over
     * the last 30 s, 2.10 deg from the step on; with drift_time 0 180 s (never
     * within the run), 3.37 and 5.10 deg, and every check below fails. */
    {
        scen sc = base;
        sc.flat = 1;
        sc.bias_step_at = 30.0;
        sc.bias_step = env_step(1.0);
        o = run(&sc, 210.0);
        CHECK(o.finite);
        CHECK(o.conv_t < 60.0);
        CHECK(o.total_rms_end < 0.5 * DEG);
        CHECK(o.total_rms_after < 3.0 * DEG);
    }

    /* every parameter validated: NaN or out of range -> SD_ERR_ARG */
    {
        sd_mekf f;
        sd_mekf_params p, d;
        sd_real mref[3] = {20, 0, 40};
        size_t i, n = sizeof(sd_mekf_params) / sizeof(sd_real);
        sd_mekf_default_params(&d);
        CHECK_EQ_INT(sd_mekf_init(&f, &d, mref, -1), SD_OK);
        for (i = 0; i < n; i++) {
            p = d;
            ((sd_real *)&p)[i] = (sd_real)NAN;
            CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, -1), SD_ERR_ARG);
            p = d;
            ((sd_real *)&p)[i] = SD_C(-1.0);
            CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, -1), SD_ERR_ARG);
        }
        p = d;
        p.latency = SD_C(-0.002); /* a sensor ahead of its timestamps: allowed */
        CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, -1), SD_OK);
        p = d;
        p.sample_delay = SD_C(1.5);
        CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, -1), SD_ERR_ARG);
        CHECK_EQ_INT(sd_mekf_init(&f, NULL, mref, -1), SD_ERR_ARG);
    }
    return check_done("test_mekf_robust");
}
