/* The multiplicative EKF (sd_mekf): convergence and gyro-bias estimation on
 * simulated motion in NED and ENU, covariance symmetric positive definite,
 * heading-only magnetometer (a magnetic disturbance cannot tilt the
 * estimate), unusable samples predicted and flagged, non-uniform steps. */
#include <string.h>

#include "check.h"
#include "truth.h"
#include "sd_mekf.h"
#include "sd_quat.h"

/* rest for the first 3 s, then smooth motion */
static void truth_rate(double t, double w[3])
{
    double g = t < 3.0 ? 0.0 : 1.0;
    w[0] = g * (0.6 * sin(0.31 * t) + 0.3 * sin(1.7 * t + 1.0));
    w[1] = g * (0.5 * sin(0.23 * t + 2.0) + 0.2 * sin(2.3 * t));
    w[2] = g * (0.7 * sin(0.17 * t + 0.5) + 0.3 * sin(1.1 * t + 3.0));
}

/* tilt angle between the true and estimated "up" directions, rad */
static double tilt_err(const double qt[4], const sd_real qe[4])
{
    double qi[4] = {qe[0], -qe[1], -qe[2], -qe[3]}, e[4];
    truth_qmul(qt, qi, e); /* same inclination as q_est q_true^-1 */
    return 2.0 * acos(fmin(1.0, sqrt(e[0] * e[0] + e[3] * e[3])));
}

/* Cholesky of the 6x6 covariance succeeds and it is exactly symmetric */
static int spd(const sd_real P[36])
{
    double L[36];
    int i, j, k;
    for (i = 0; i < 6; i++)
        for (j = 0; j < 6; j++)
            if (P[i * 6 + j] != P[j * 6 + i])
                return 0;
    memset(L, 0, sizeof L);
    for (i = 0; i < 6; i++)
        for (j = 0; j <= i; j++) {
            double s = P[i * 6 + j];
            for (k = 0; k < j; k++)
                s -= L[i * 6 + k] * L[j * 6 + k];
            if (i == j) {
                if (!(s > 0.0))
                    return 0;
                L[i * 6 + i] = sqrt(s);
            } else {
                L[i * 6 + j] = s / L[j * 6 + j];
            }
        }
    return 1;
}

typedef struct {
    int enu;
    double dt_jitter;          /* relative random step variation */
    double dist_from, dist_to; /* magnetic disturbance window, s */
    int nan_acc_at, nan_mag_at, nan_gyr_at, bad_dt_at;
    int gap_at; /* a 5 s gap in the data before this sample */
} scenario;

typedef struct {
    double rms_last, max_tilt_dist, bias_err_after_rest, final_err;
    int flags_or, rejected, all_spd, finite;
    int nan_acc_flags, nan_mag_flags, nan_gyr_flags, bad_dt_flags;
} outcome;

static outcome run(const scenario *sc)
{
    const double bias[3] = {0.01, -0.02, 0.015};
    const double T = 120.0, dt0 = 0.01;
    double f_nav[3], m_nav[3], w[3], sum2 = 0.0, t_prev = 0.0;
    sd_real mref[3];
    sd_mekf f;
    sd_mekf_params p;
    truth tr = {{0.9, 0.1, -0.2, 0.3}, 0.0};
    outcome o;
    int k = 0, n_last = 0, i;
    double n = sqrt(0.81 + 0.01 + 0.04 + 0.09);
    for (i = 0; i < 4; i++)
        tr.q[i] /= n;
    memset(&o, 0, sizeof o);
    o.all_spd = 1;
    o.finite = 1;
    if (sc->enu) { /* ENU: specific force up, field [E, N, U] */
        f_nav[0] = 0, f_nav[1] = 0, f_nav[2] = 9.81;
        m_nav[0] = -1.2, m_nav[1] = 19.5, m_nav[2] = -45.0;
    } else {
        f_nav[0] = 0, f_nav[1] = 0, f_nav[2] = -9.81;
        m_nav[0] = 19.5, m_nav[1] = -1.2, m_nav[2] = 45.0;
    }
    for (i = 0; i < 3; i++)
        mref[i] = (sd_real)m_nav[i];
    sd_mekf_default_params(&p);
    p.latency = SD_C(0.0); /* the simulated sensor has none */
    CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, sc->enu ? 1 : -1), SD_OK);
    while (tr.t < T) {
        sd_real g[3], a[3], m[3], dts;
        double dt = dt0 * (1.0 + sc->dt_jitter * (2.0 * check_uniform() - 1.0));
        int fl;
        if (k == sc->gap_at) /* the sensor stream stops for 5 s */
            while (tr.t - t_prev < 5.0)
                truth_step(&tr, dt0, w, truth_rate);
        truth_step(&tr, dt, w, truth_rate);
        for (i = 0; i < 3; i++)
            g[i] = (sd_real)(w[i] + bias[i] + 0.002 * check_normal());
        truth_body_vec(tr.q, f_nav, 0.02, a);
        truth_body_vec(tr.q, m_nav, 0.3, m);
        if (tr.t > sc->dist_from && tr.t < sc->dist_to) { /* a magnet near the sensor */
            double qd[4] = {tr.q[0], tr.q[1], tr.q[2], tr.q[3]};
            sd_real off[3];
            double offn[3] = {40.0, -25.0, 10.0};
            truth_body_vec(qd, offn, 0.0, off);
            for (i = 0; i < 3; i++)
                m[i] += off[i];
        }
        dts = (sd_real)(tr.t - t_prev);
        if (k == sc->nan_acc_at)
            a[1] = (sd_real)NAN;
        if (k == sc->nan_mag_at)
            m[0] = (sd_real)NAN;
        if (k == sc->nan_gyr_at)
            g[2] = (sd_real)NAN;
        if (k == sc->bad_dt_at)
            dts = SD_C(0.0);
        fl = sd_mekf_step(&f, g, a, m, k == 0 ? SD_C(0.0) : dts);
        t_prev = tr.t;
        o.flags_or |= fl;
        if (fl & SD_FLAG_REJECTED)
            o.rejected++;
        if (k == sc->nan_acc_at)
            o.nan_acc_flags = fl;
        if (k == sc->nan_mag_at)
            o.nan_mag_flags = fl;
        if (k == sc->nan_gyr_at)
            o.nan_gyr_flags = fl;
        if (k == sc->bad_dt_at)
            o.bad_dt_flags = fl;
        if (!check_quat_finite(f.q_out) || !check_quat_finite(f.q))
            o.finite = 0;
        if (k % 97 == 0 && !spd(f.P))
            o.all_spd = 0;
        if (tr.t > 2.9 && tr.t < 3.0) {
            double e = 0.0;
            for (i = 0; i < 3; i++)
                e = fmax(e, fabs((double)f.b[i] - bias[i]));
            o.bias_err_after_rest = e;
        }
        if (tr.t > sc->dist_from && tr.t < sc->dist_to + 5.0)
            o.max_tilt_dist = fmax(o.max_tilt_dist, tilt_err(tr.q, f.q_out));
        if (tr.t > T - 60.0) {
            double qt[4] = {tr.q[0], tr.q[1], tr.q[2], tr.q[3]};
            sd_real qts[4];
            double e;
            for (i = 0; i < 4; i++)
                qts[i] = (sd_real)qt[i];
            e = check_quat_angle(qts, f.q_out);
            sum2 += e * e;
            n_last++;
        }
        k++;
    }
    {
        sd_real qts[4];
        for (i = 0; i < 4; i++)
            qts[i] = (sd_real)tr.q[i];
        o.final_err = check_quat_angle(qts, f.q_out);
    }
    o.rms_last = sqrt(sum2 / n_last);
    return o;
}

static const double DEG = 3.14159265358979323846 / 180.0;

int main(void)
{
    scenario base = {0, 0.0, -1.0, -1.0, -1, -1, -1, -1, -1};
    outcome o;
    int enu;

    for (enu = 0; enu < 2; enu++) {
        scenario sc = base;
        sc.enu = enu;
        o = run(&sc);
        CHECK(o.finite);
        CHECK(o.all_spd);
        CHECK(o.rms_last < 0.5 * DEG);
        CHECK(o.final_err < 1.0 * DEG);
        /* 1.5 s of rest detected within the first 3 s: bias to ~0.1 deg/s */
        CHECK(o.bias_err_after_rest < 0.002);
        CHECK_EQ_INT(o.rejected, 0);
    }

    /* non-uniform steps (+-40 %) */
    {
        scenario sc = base;
        sc.dt_jitter = 0.4;
        o = run(&sc);
        CHECK(o.finite);
        CHECK(o.rms_last < 0.5 * DEG);
    }

    /* a magnet next to the sensor for 20 s: rejected, the tilt stays put */
    {
        scenario sc = base;
        sc.dist_from = 40.0;
        sc.dist_to = 60.0;
        o = run(&sc);
        CHECK(o.rejected > 1000);
        CHECK(o.max_tilt_dist < 0.5 * DEG);
        CHECK(o.rms_last < 1.0 * DEG);
        CHECK(o.all_spd);
    }

    /* a 5 s gap: one long prediction, then back on track */
    {
        scenario sc = base;
        sc.gap_at = 4000;
        o = run(&sc);
        CHECK(o.finite);
        CHECK(o.all_spd);
        CHECK(o.rms_last < 1.0 * DEG);
    }

    /* unusable samples: predicted, flagged, never NaN */
    {
        scenario sc = base;
        sc.nan_acc_at = 500;
        sc.nan_mag_at = 700;
        sc.nan_gyr_at = 900;
        sc.bad_dt_at = 1100;
        o = run(&sc);
        CHECK(o.finite);
        CHECK(o.nan_acc_flags & SD_FLAG_NO_MEAS);
        CHECK(o.nan_mag_flags & SD_FLAG_NO_MAG);
        CHECK(!(o.nan_mag_flags & SD_FLAG_NO_MEAS)); /* the tilt update still ran */
        CHECK(o.nan_gyr_flags & SD_FLAG_BAD_GYRO);
        CHECK(o.bad_dt_flags & SD_FLAG_BAD_DT);
        CHECK(o.rms_last < 0.5 * DEG);
    }

    /* not initialised until a usable acc + mag pair; bad reference refused */
    {
        sd_mekf f;
        sd_mekf_params p;
        sd_real mref[3] = {20, 0, 40}, vert[3] = {0, 0, 40}, g[3] = {0, 0, 0};
        sd_real a_nan[3] = {(sd_real)NAN, 0, -9.81f}, a[3] = {0, 0, -9.81f}, m[3] = {20, 1, 40};
        sd_mekf_default_params(&p);
        CHECK_EQ_INT(sd_mekf_init(&f, &p, vert, -1), SD_ERR_ARG);
        CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, 0), SD_ERR_ARG);
        CHECK_EQ_INT(sd_mekf_init(&f, &p, mref, -1), SD_OK);
        CHECK_EQ_INT(sd_mekf_step(&f, g, a_nan, m, 0), SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS);
        CHECK(!f.initialized);
        CHECK_EQ_INT(sd_mekf_step(&f, g, a, m, 0), 0);
        CHECK(f.initialized);
        /* level, and heading: the field's horizontal part points north */
        CHECK_NEAR(f.q[1], 0.0, 1e-6);
        CHECK_NEAR(f.q[2], 0.0, 1e-6);
        CHECK_NEAR(fabs((double)f.q[3]), sin(0.5 * atan2(1.0, 20.0)), 1e-5);
    }
    return check_done("test_mekf");
}
