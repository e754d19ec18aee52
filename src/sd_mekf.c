#include "sd_mekf.h"

#include <string.h>
#include "sd_kinematics.h"
#include "sd_quat.h"
#include "sd_triad.h"

#define IX(i, j) ((i) * 6 + (j))

/* a . b (out of line on the AVR: a call is a fifth of the flash) */
SD_HELPER sd_real dot3(const sd_real a[3], const sd_real b[3])
{
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2];
}

/* out = R v (R row-major 3x3) */
static void rot(const sd_real R[9], const sd_real v[3], sd_real out[3])
{
    int i;
    for (i = 0; i < 3; i++)
        out[i] = R[i * 3] * v[0] + R[i * 3 + 1] * v[1] + R[i * 3 + 2] * v[2];
}

/* a table (in flash on the AVR: one copy instead of a store per field) */
static const sd_mekf_params SD_FLASH mekf_defaults = {
    /* Consumer MEMS IMU (datasheet class of the ICM-20x/BMI160 family);
     * reasons for each value in docs/filters.md. */
    .gyr_noise = SD_C(1e-4),  /* 0.006 deg/s/sqrt(Hz) */
    .gyr_scale = SD_C(0.01),  /* 1 % scale factor / 0.6 deg misalignment */
    .bias_rw = SD_C(1e-4),    /* rad/s/sqrt(s), chosen leave-one-group-out (bench/tune_mekf.py) */
    .bias_init = SD_C(0.01),  /* 0.6 deg/s */
    .gravity = SD_C(9.80665), /* standard gravity (python: constants.G0) */
    .acc_noise = SD_C(0.004), /* m/s^2/sqrt(Hz) */
    .acc_dist = SD_C(0.02),   /* m/s^2 left after the low-pass */
    .acc_tau = SD_C(0.5),     /* s */
    .acc_lp_tau = SD_C(3.0),  /* s */
    .acc_lp_zeta = SD_C(0.5),
    .mag_dist = SD_C(0.05), /* indoor field inhomogeneity, 5 % */
    .mag_tau = SD_C(5.0),   /* s, leave-one-group-out (the folds differ: docs/filters.md) */
    .mag_gate = SD_C(0.1),
    .mag_gate_dip = SD_C(0.17), /* 10 deg */
    .mag_ref_tau = SD_C(20.0),
    .mag_new_time = SD_C(20.0),
    .mag_new_gyr = SD_C(0.35), /* 20 deg/s */
    .rest_tau = SD_C(0.5),
    .rest_gyr = SD_C(0.035), /* 2 deg/s */
    .rest_acc = SD_C(0.5),
    .rest_time = SD_C(1.5),
    .max_gap = SD_C(0.5),
    .latency = SD_C(0.004),    /* s, DLPF group delay of a MEMS gyro at ~90 Hz bandwidth */
    .sample_delay = SD_C(0.5), /* samples anti-aliased over their step (chip DLPF, averaging) */
    .gyr_hold = SD_C(1.0),     /* rad/s: rate unknown while the gyro is missing */
    .mag_learn_time = SD_C(10.0),
    .head_rw = SD_C(0.01),  /* rad/sqrt(s), chosen leave-one-group-out */
    .tilt_init = SD_C(1.0), /* rad: unknown at a start in motion; leave-one-group-out */
    .heading_init = SD_C(0.2),
    .mag_off_rw = SD_C(0.02),
    .drift_time = SD_C(40.0), /* s, chosen on simulation (bench/tune_drift_time.py) */
};

void sd_mekf_default_params(sd_mekf_params *p)
{
    SD_FLASH_COPY(p, &mekf_defaults, sizeof *p);
}

/* every parameter finite and in its range: a NaN or negative noise would
 * poison P silently. All fields are sd_real: walked as an array (a loop is
 * far smaller on the AVR than a list of the fields). */
static int params_ok(const sd_mekf_params *p)
{
    const sd_real *v = (const sd_real *)p;
    size_t i, n = sizeof *p / sizeof(sd_real);
    for (i = 0; i < n; i++) {
        const sd_real *x = v + i;
        if (!SD_FINITE(*x))
            return 0;
        if (x == &p->latency) /* may be negative (a sensor ahead of its timestamps) */
            continue;
        if (x == &p->gyr_scale || x == &p->bias_rw || x == &p->mag_new_gyr || x == &p->head_rw ||
            x == &p->sample_delay || x == &p->mag_off_rw || x == &p->drift_time) {
            if (*x < SD_C(0.0))
                return 0;
        } else if (!(*x > SD_C(0.0))) {
            return 0;
        }
    }
    return SD_FABS(p->latency) <= p->max_gap && p->sample_delay <= SD_C(1.0);
}

/* a in [-2 pi, 2 pi] (a difference of two atan2) -> [-pi, pi]; no loop,
 * so no input can hang it */
static sd_real wrap_pi(sd_real a)
{
    if (a > SD_PI)
        a -= SD_C(2.0) * SD_PI;
    else if (a < -SD_PI)
        a += SD_C(2.0) * SD_PI;
    return a;
}

int sd_mekf_init(sd_mekf *f, const sd_mekf_params *p, const sd_real mag_ref[3], int up)
{
    if (up != 1 && up != -1)
        return SD_ERR_ARG;
    if (!p || !params_ok(p))
        return SD_ERR_ARG;
    if (!(SD_FINITE(mag_ref[0]) && SD_FINITE(mag_ref[1])) ||
        !(mag_ref[0] * mag_ref[0] + mag_ref[1] * mag_ref[1] > SD_EPS * SD_EPS))
        return SD_ERR_ARG;
    /* every state and flag 0 (IEEE 0.0: all bits 0); par is the last member,
     * so p may point to f->par itself */
    memset(f, 0, offsetof(sd_mekf, par));
    f->par = *p;
    f->up = up > 0 ? SD_C(1.0) : SD_C(-1.0);
    f->head_ref = SD_ATAN2(mag_ref[1], mag_ref[0]);
    sd_quat_identity(f->q);
    return SD_OK;
}

/* f->q = q turned about the vertical so that the field's horizontal part
 * (mag seen through q) points along head_ref. Out of line on the AVR: its
 * locals stay off the stack of the TRIAD call before it (the image's peak). */
SD_HELPER void heading_to_ref(sd_mekf *f, const sd_real q[4], const sd_real mag[3])
{
    sd_real R[9], mn[3], h, dq[4];
    sd_quat_to_dcm(q, R);
    rot(R, mag, mn);
    /* rotate about nav z by head_ref - h */
    h = SD_C(0.5) * (f->head_ref - SD_ATAN2(mn[1], mn[0]));
    dq[0] = SD_COS(h);
    dq[1] = dq[2] = SD_C(0.0);
    dq[3] = SD_SIN(h);
    sd_quat_mul(dq, q, f->q);
    sd_quat_normalize(f->q);
}

/* Attitude from one sample: tilt from acc exactly, heading from the
 * horizontal part of mag against head_ref (gravity-first TRIAD). Without a
 * usable field (or one parallel to gravity): the shortest rotation taking acc
 * to up, heading left free (f->head_free) until a field sample sets it.
 * Returns 0 or -1 (no usable acc). */
SD_HELPER int initial_attitude(sd_mekf *f, const sd_real acc[3], const sd_real mag[3], int mag_ok)
{
    sd_real ar[3], mr[3], q[4], n;
    sd_triad_ref ref;
    ar[0] = ar[1] = SD_C(0.0);
    ar[2] = f->up;
    /* any horizontal reference: heading is fixed below against head_ref */
    mr[0] = SD_C(1.0);
    mr[1] = SD_C(0.0);
    mr[2] = SD_C(0.0);
    if (mag_ok && sd_triad_ref_init(&ref, ar, mr, SD_TRIAD_GRAVITY_FIRST) == SD_OK &&
        sd_triad(&ref, acc, mag, q) == SD_OK) {
        heading_to_ref(f, q, mag);
        f->head_free = 0;
        return 0;
    }
    /* q = [1 + a.u, a x u] (normalised) rotates the unit acc a onto u = up e_z */
    n = SD_SQRT(dot3(acc, acc));
    if (!(n > SD_EPS))
        return -1;
    f->q[0] = SD_C(1.0) + f->up * acc[2] / n;
    f->q[1] = f->up * acc[1] / n;
    f->q[2] = -f->up * acc[0] / n;
    f->q[3] = SD_C(0.0);
    if (!(f->q[0] > SD_C(1e-6))) { /* upside down: half a turn about x */
        f->q[0] = SD_C(0.0);
        f->q[1] = SD_C(1.0);
        f->q[2] = SD_C(0.0);
    }
    sd_quat_normalize(f->q);
    f->head_free = 1;
    return 0;
}

/* Tilt update from the low-passed specific force: it measures the tilt error
 * as it was over the low-pass window, i.e. dtheta_j + m . db, where m (row j
 * of f->lag) is how far a unit bias error has moved the tilt since then.
 * H = e_j + [0 0 0 m] (m NULL: H = e_j); optimal gain; P -= ph ph^T / s. Without the bias
 * term the bias would hardly be observable in motion: the window lags the
 * state by ~2 s. */
static void update_tilt(sd_real P[36], sd_real dx[6], int j, const sd_real *m, sd_real z, sd_real r)
{
    sd_real ph[6], s, k, nu = z - dx[j];
    int a, b;
    for (a = 0; a < 6; a++) {
        ph[a] = P[IX(a, j)];
        if (m) /* NULL: H = e_j (the rest bias update) */
            ph[a] += P[IX(a, 3)] * m[0] + P[IX(a, 4)] * m[1] + P[IX(a, 5)] * m[2];
    }
    s = ph[j] + r;
    if (m) {
        s += dot3(m, ph + 3);
        nu -= dot3(m, dx + 3);
    }
    if (!(s > SD_C(0.0)))
        return;
    k = SD_C(1.0) / s;
    for (a = 0; a < 6; a++) {
        sd_real ka = ph[a] * k;
        dx[a] += ka * nu;
        for (b = a; b < 6; b++) {
            sd_real v = P[IX(a, b)] - ka * ph[b];
            P[IX(a, b)] = v;
            P[IX(b, a)] = v;
        }
    }
}

/* Heading update, H = e_3, with no gain on the tilt states: the
 * magnetometer cannot tilt the estimate. Heading and bias get their optimal
 * gains (the vertical bias component is observable only through heading).
 * For this masked gain K = M p / s (M = diag(0, 0, 1, 1, 1, 1)) the Joseph
 * form P' = (I-KH)P(I-KH)^T + K r K^T expands to P'_ab = P_ab - p_a p_b / s
 * unless both a and b are tilt states (then unchanged). */
SD_HELPER void update_heading(sd_real P[36], sd_real dx[6], sd_real nu, sd_real r)
{
    sd_real p[6], s, k;
    int a, b;
    for (b = 0; b < 6; b++)
        p[b] = P[IX(2, b)];
    s = p[2] + r;
    if (!(s > SD_C(0.0)))
        return;
    k = SD_C(1.0) / s;
    for (a = 2; a < 6; a++) {
        sd_real ka = p[a] * k;
        dx[a] += ka * nu;
        for (b = 0; b < 6; b++) {
            sd_real v;
            if (b >= 2 && b < a)
                continue; /* done as (b, a) */
            v = P[IX(a, b)] - ka * p[b];
            P[IX(a, b)] = v;
            P[IX(b, a)] = v;
        }
    }
}

/* Variance of angle state i at most cap: row and column i scaled (D P D
 * keeps P symmetric positive semi-definite). */
SD_HELPER void cap_angle(sd_real P[36], int i, sd_real cap)
{
    sd_real c;
    int j;
    if (!(P[IX(i, i)] > cap))
        return;
    c = SD_SQRT(cap / P[IX(i, i)]);
    for (j = 0; j < 6; j++) {
        P[IX(i, j)] *= c;
        P[IX(j, i)] *= c;
    }
}

SD_HELPER void predict(sd_mekf *f, const sd_real gyr[3], sd_real dt, sd_real R[9])
{
    /* Global error: dtheta' = -R db - R n_g. Phi = [[I, -R dt], [0, I]].
     * Ptt' = Ptt - dt (C + C^T) + dt^2 A R^T + Qt,  C = R Pbt, A = R Pbb
     * Ptb' = Ptb - dt A,  Pbb' = Pbb + Qb. */
    sd_real w[3], A[9], C[9], wn2, qt, qb;
    sd_real *P = f->P;
    int i, j;
    for (i = 0; i < 3; i++)
        w[i] = gyr[i] - f->b[i];
    /* R at the end of the step (O(w dt) from the start: immaterial for P),
     * reused by the updates */
    sd_kin_step(f->q, w, dt);
    sd_quat_to_dcm(f->q, R);
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            /* columns j of Pbb and Pbt, read as rows (P is symmetric) */
            A[i * 3 + j] = dot3(R + i * 3, &P[IX(3 + j, 3)]);
            C[i * 3 + j] = dot3(R + i * 3, &P[IX(j, 3)]);
        }
    /* Gyro white noise plus scale-factor/misalignment error s, a rate
     * error ~ s |w| seen as white noise: Qt = (N^2 + s^2 |w|^2) dt I. */
    wn2 = dot3(w, w);
    qt = (f->par.gyr_noise * f->par.gyr_noise + f->par.gyr_scale * f->par.gyr_scale * wn2) * dt;
    qb = f->par.bias_rw * f->par.bias_rw * dt;
    for (i = 0; i < 3; i++)
        for (j = i; j < 3; j++) {
            sd_real s = dot3(A + i * 3, R + j * 3);
            s = P[IX(i, j)] - dt * (C[i * 3 + j] + C[j * 3 + i]) + dt * dt * s;
            if (i == j)
                s += i == 2 ? qt + f->par.head_rw * f->par.head_rw * dt : qt;
            P[IX(i, j)] = s;
            P[IX(j, i)] = s;
        }
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            sd_real v = P[IX(i, 3 + j)] - dt * A[i * 3 + j];
            P[IX(i, 3 + j)] = v;
            P[IX(3 + j, i)] = v;
        }
    for (i = 3; i < 6; i++)
        P[IX(i, i)] += qb;
}

/* No gyro sample: the attitude is held, while the body turns at an unknown
 * rate of std gyr_hold. A constant unknown rate makes the error grow
 * linearly, variance (gyr_hold t)^2 after an outage of t: each step adds
 * gyr_hold^2 ((t)^2 - (t - dt)^2) to every angle variance (capped at pi^2,
 * where an angle stops being a small error). */
SD_HELPER void hold(sd_mekf *f, sd_real dt)
{
    sd_real g2 = f->par.gyr_hold * f->par.gyr_hold, t, q;
    int i;
    f->gyr_out_t += dt;
    t = f->gyr_out_t;
    q = g2 * dt * (SD_C(2.0) * t - dt);
    for (i = 0; i < 3; i++) {
        f->P[IX(i, i)] += q;
        cap_angle(f->P, i, SD_PI * SD_PI);
    }
}

/* the rest test's block starts empty (a (re)start, after a gyro outage) */
static void rest_block_clear(sd_mekf *f)
{
#if SD_MEKF_REST_BLOCK
    int i;
    f->rb_t = SD_C(0.0);
    for (i = 0; i < 3; i++)
        f->rb_g[i] = f->rb_a[i] = SD_C(0.0);
#else
    (void)f;
#endif
}

SD_HELPER void rest_detect(sd_mekf *f, const sd_real gyr[3], const sd_real acc[3], sd_real dt)
{
    const sd_mekf_params *p = &f->par;
    sd_real a, dg = SD_C(0.0), da = SD_C(0.0), gl = SD_C(0.0);
    int i;
#if SD_MEKF_REST_BLOCK
    sd_real gm[3], am[3];
    if (f->rb_t > SD_C(0.0) || dt < SD_MEKF_REST_DT) {
        /* a short step: the block's mean, judged once the block is long enough (the
         * decision holds meanwhile) */
        f->rb_t += dt;
        for (i = 0; i < 3; i++) {
            f->rb_g[i] += gyr[i] * dt;
            f->rb_a[i] += acc[i] * dt;
        }
        if (f->rb_t < SD_MEKF_REST_DT)
            return;
        dt = f->rb_t;
        for (i = 0; i < 3; i++) {
            gm[i] = f->rb_g[i] / dt;
            am[i] = f->rb_a[i] / dt;
            f->rb_g[i] = f->rb_a[i] = SD_C(0.0);
        }
        f->rb_t = SD_C(0.0);
        gyr = gm;
        acc = am;
    }
#endif
    a = dt / (p->rest_tau + dt);
    for (i = 0; i < 3; i++) {
        sd_real e;
        f->gyr_lp[i] += a * (gyr[i] - f->gyr_lp[i]);
        f->acc_lp[i] += a * (acc[i] - f->acc_lp[i]);
        e = gyr[i] - f->gyr_lp[i];
        dg += e * e;
        e = acc[i] - f->acc_lp[i];
        da += e * e;
        gl += f->gyr_lp[i] * f->gyr_lp[i];
    }
    /* a slow steady rotation is no rest: |gyr_lp| must also be small */
    if (dg < p->rest_gyr * p->rest_gyr && da < p->rest_acc * p->rest_acc &&
        gl < SD_C(4.0) * p->rest_gyr * p->rest_gyr) {
        /* half a step of slack: a rest_time that is a whole number of steps
         * would otherwise be a rounding tie between float and double */
        f->rest_t += dt;
        f->rest = f->rest_t + SD_C(0.5) * dt >= p->rest_time;
    } else {
        f->rest_t = SD_C(0.0);
        f->rest = 0;
    }
}

/* Squared distance of the field (h, v) from (h0, v0); *inside: its norm
 * within gate |(h0, v0)| of the reference's and its dip within dip_tol
 * (as a sine: |h0 v - v0 h| = |B| |B0| |sin(dip - dip0)|, no atan2). The
 * norm does not depend on the tilt estimate, the dip does. */
static sd_real field_dist(sd_real h, sd_real v, sd_real h0, sd_real v0, sd_real gate,
                          sd_real dip_tol, int *inside)
{
    sd_real dh = h - h0, dv = v - v0, n = SD_SQRT(h * h + v * v), n0 = SD_SQRT(h0 * h0 + v0 * v0);
    *inside = SD_FABS(n - n0) < gate * n0 && SD_FABS(h0 * v - v0 * h) < dip_tol * n * n0;
    return dh * dh + dv * dv;
}

/* Magnetic reference bookkeeping on the field's heading-invariant parts
 * (h horizontal, v vertical, in the magnetometer's unit): returns 1 when the
 * field agrees with the learned reference, and sets *d2 to the squared
 * deviation. dt = 0 (re)starts the 50 ms low-pass on this sample.
 * The reference is first learned over mag_learn_time as a mean of all
 * samples weighted by how well the tilt (which h and v depend on) is known,
 * 1 / (P_xx + P_yy + mag_dist^2); no sample is gated while learning. Then it
 * follows consistent samples over mag_ref_tau; the dip gate widens by three
 * tilt standard deviations (a tilt error moves the dip by as much). */
static int mag_check(sd_mekf *f, sd_real h, sd_real v, sd_real dt, sd_real *d2)
{
    const sd_mekf_params *p = &f->par;
    sd_real a = dt / (SD_C(0.05) + dt), ar = dt / (p->mag_ref_tau + dt);
    sd_real gl, tv = f->P[IX(0, 0)] + f->P[IX(1, 1)];
    int ok, cand;
    if (dt > SD_C(0.0)) {
        f->mh_lp += a * (h - f->mh_lp);
        f->mv_lp += a * (v - f->mv_lp);
    } else { /* (re)start */
        f->mh_lp = h;
        f->mv_lp = v;
    }
    if (!f->have_mref) {
        f->mh_ref = f->mh_cand = f->mh_lp = h;
        f->mv_ref = f->mv_cand = f->mv_lp = v;
        f->cand_t = SD_C(0.0);
        f->mref_t = SD_C(0.0);
        f->mref_w = SD_C(0.0);
        f->have_mref = 1;
    }
    if (f->mref_t < p->mag_learn_time) {
        sd_real w = dt / (tv + p->mag_dist * p->mag_dist);
        f->mref_t += dt;
        f->mref_w += w;
        if (f->mref_w > SD_C(0.0)) {
            w /= f->mref_w;
            f->mh_ref += w * (f->mh_lp - f->mh_ref);
            f->mv_ref += w * (f->mv_lp - f->mv_ref);
        }
        *d2 =
            field_dist(f->mh_lp, f->mv_lp, f->mh_ref, f->mv_ref, p->mag_gate, p->mag_gate_dip, &ok);
        f->mh_cand = f->mh_lp;
        f->mv_cand = f->mv_lp;
        f->cand_t = SD_C(0.0);
        f->mag_ok = 1;
        return 1;
    }
    *d2 = field_dist(f->mh_lp, f->mv_lp, f->mh_ref, f->mv_ref, p->mag_gate,
                     p->mag_gate_dip + SD_C(3.0) * SD_SQRT(tv), &ok);
    if (ok) {
        f->mh_ref += ar * (f->mh_lp - f->mh_ref);
        f->mv_ref += ar * (f->mv_lp - f->mv_ref);
    }
    /* a new field is adopted once it stayed consistent for mag_new_time of
     * rotation (a body-fixed disturbance would not stay consistent) */
    field_dist(f->mh_lp, f->mv_lp, f->mh_cand, f->mv_cand, p->mag_gate, p->mag_gate_dip, &cand);
    if (cand) {
        gl = dot3(f->gyr_lp, f->gyr_lp);
        if (gl >= p->mag_new_gyr * p->mag_new_gyr)
            f->cand_t += dt;
        f->mh_cand += ar * (f->mh_lp - f->mh_cand);
        f->mv_cand += ar * (f->mv_lp - f->mv_cand);
        if (!ok && f->cand_t + SD_C(0.5) * dt >= p->mag_new_time) {
            f->mh_ref = f->mh_cand;
            f->mv_ref = f->mv_cand;
            ok = 1;
            *d2 = SD_C(0.0);
        }
    } else {
        f->mh_cand = f->mh_lp;
        f->mv_cand = f->mv_lp;
        f->cand_t = SD_C(0.0);
    }
    f->mag_ok = ok;
    return ok;
}

/* v += w x v */
static void cross_add(const sd_real w[3], sd_real v[3])
{
    sd_real c[3];
    int i;
    sd_cross(w, v, c);
    for (i = 0; i < 3; i++)
        v[i] += c[i];
}

static int vec_ok(const sd_real v[3])
{
    return SD_FINITE(v[0]) && SD_FINITE(v[1]) && SD_FINITE(v[2]) && dot3(v, v) > SD_EPS * SD_EPS;
}

/* (Re)start from the attitude just set by initial_attitude. After a gap in
 * the data (f->restart) the gyro bias, its covariance and the magnetic
 * reference stay: they do not depend on the lost attitude. */
SD_HELPER void reset(sd_mekf *f, const sd_real gyr[3], const sd_real acc[3], int gyr_ok)
{
    const sd_mekf_params *p = &f->par;
    sd_real Pbb[9];
    int i, j;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++)
            Pbb[i * 3 + j] = f->restart ? f->P[IX(3 + i, 3 + j)]
                                        : (i == j ? p->bias_init * p->bias_init : SD_C(0.0));
    for (i = 0; i < 36; i++)
        f->P[i] = SD_C(0.0);
    f->P[IX(0, 0)] = f->P[IX(1, 1)] = p->tilt_init * p->tilt_init;
    f->P[IX(2, 2)] = p->heading_init * p->heading_init;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++)
            f->P[IX(3 + i, 3 + j)] = Pbb[i * 3 + j];
    for (i = 0; i < 3; i++) {
        if (!f->restart)
            f->b[i] = SD_C(0.0);
        f->gyr_lp[i] = gyr_ok ? gyr[i] : SD_C(0.0);
        f->acc_lp[i] = acc[i];
    }
    f->acc_n[0] = f->acc_n[1] = SD_C(0.0);
    f->acc_n[2] = f->up * SD_SQRT(dot3(acc, acc));
    for (i = 0; i < 3; i++)
        f->acc_n1[i] = SD_C(0.0);
    for (i = 0; i < 6; i++)
        f->lag[i] = f->lag1[i] = SD_C(0.0);
    f->acc_t = SD_C(0.0);
    f->gyr_out_t = SD_C(0.0);
    f->nu_lp = f->head_var = SD_C(0.0);
    f->rest_t = SD_C(0.0);
    f->rest = 0;
    f->rest_axis = 0;
    rest_block_clear(f);
    if (!f->restart)
        f->have_mref = 0;
    f->restart = 0;
    f->initialized = 1;
}

/* The output attitude: the state propagated with the current rate over
 * h = latency + (sample_delay - 1/2) dt. latency is the sensor's own delay
 * (its internal filters); a sample that is the mean over its step describes
 * the middle of the step (sample_delay 1/2), while the prediction, which
 * applies each sample to the whole step ending at it, is dt/2 ahead of the
 * time the sample describes. */
SD_HELPER void output(sd_mekf *f, const sd_real gyr[3], int gyr_ok, sd_real dt)
{
    const sd_mekf_params *p = &f->par;
    sd_real w[3], h;
    int i;
    for (i = 0; i < 4; i++)
        f->q_out[i] = f->q[i];
    h = p->latency + (p->sample_delay - SD_C(0.5)) * dt;
    if (!gyr_ok || h == SD_C(0.0))
        return;
    for (i = 0; i < 3; i++)
        w[i] = gyr[i] - f->b[i];
    sd_kin_step(f->q_out, w, h);
}

/* The field's low-pass (and a reference not yet learned) restarted on this
 * sample, seen through the current attitude */
static void mag_restart(sd_mekf *f, const sd_real mag[3])
{
    sd_real R[9], mn[3], d2;
    sd_quat_to_dcm(f->q, R);
    rot(R, mag, mn);
    mag_check(f, SD_SQRT(mn[0] * mn[0] + mn[1] * mn[1]), f->up * mn[2], SD_C(0.0), &d2);
}

/* First sample (or first after a gap): attitude, covariance, filter states
 * and the magnetic reference from this acc (+ mag) sample. Returns 1 if started. */
static int start(sd_mekf *f, const sd_real gyr[3], const sd_real acc[3], const sd_real mag[3],
                 int acc_ok, int mag_ok, int gyr_ok)
{
    if (!acc_ok || initial_attitude(f, acc, mag, mag_ok) != 0)
        return 0;
    reset(f, gyr, acc, gyr_ok);
    output(f, gyr, 0, SD_C(0.0));
    if (!f->head_free)
        mag_restart(f, mag);
    return 1;
}

/* (x, y) <- rotation by the angle of (cos, sin) = (c, s) */
SD_HELPER void rot2(sd_real *x, sd_real *y, sd_real c, sd_real s)
{
    sd_real a = *x;
    *x = c * a - s * *y;
    *y = s * a + c * *y;
}

/* Turn the attitude about the vertical by nu (no small-angle step), and the
 * navigation-frame filter states with it: the first field sample after a
 * start without one, and the start's heading mean. */
static void set_heading(sd_mekf *f, sd_real nu, sd_real var)
{
    sd_real c = SD_COS(SD_C(0.5) * nu), s = SD_SIN(SD_C(0.5) * nu), dq[4];
    sd_real c2 = c * c - s * s, s2 = SD_C(2.0) * c * s; /* cos nu, sin nu */
    int j, lp;
    dq[0] = c;
    dq[1] = dq[2] = SD_C(0.0);
    dq[3] = s;
    sd_quat_mul(dq, f->q, f->q);
    sd_quat_normalize(f->q);
    /* the derivative states are zero during the start's plain mean */
    lp = f->acc_t >= f->par.acc_lp_tau;
    rot2(&f->acc_n[0], &f->acc_n[1], c2, s2);
    if (lp)
        rot2(&f->acc_n1[0], &f->acc_n1[1], c2, s2);
    for (j = 0; j < 3; j++) {
        rot2(&f->lag[j], &f->lag[3 + j], c2, s2);
        if (lp)
            rot2(&f->lag1[j], &f->lag1[3 + j], c2, s2);
    }
    /* heading now known to variance var, uncorrelated with the rest */
    for (j = 0; j < 6; j++)
        f->P[IX(2, j)] = f->P[IX(j, 2)] = SD_C(0.0);
    f->P[IX(2, 2)] = var;
    f->head_free = 0;
}

int sd_mekf_step(sd_mekf *f, const sd_real gyr[3], const sd_real acc[3], const sd_real mag[3],
                 sd_real dt)
{
    const sd_mekf_params *p = &f->par;
    sd_real dx[6] = {0, 0, 0, 0, 0, 0};
    sd_real R[9];
    int acc_ok = vec_ok(acc), mag_ok = vec_ok(mag);
    int gyr_ok = SD_FINITE(gyr[0]) && SD_FINITE(gyr[1]) && SD_FINITE(gyr[2]);
    int flags = mag_ok ? 0 : SD_FLAG_NO_MAG, i;

    if (!f->initialized)
        return start(f, gyr, acc, mag, acc_ok, mag_ok, gyr_ok)
                   ? flags
                   : flags | SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
    if (!(dt > SD_C(0.0)) || !SD_FINITE(dt))
        return flags | SD_FLAG_BAD_DT;
    if (dt > p->max_gap) {
        /* no rate is known over the gap: the attitude is lost, restart it
         * from this or the next usable accelerometer sample */
        f->initialized = 0;
        f->restart = 1;
        return start(f, gyr, acc, mag, acc_ok, mag_ok, gyr_ok)
                   ? flags | SD_FLAG_BAD_DT
                   : flags | SD_FLAG_BAD_DT | SD_FLAG_NOT_INIT | SD_FLAG_NO_MEAS;
    }
    if (gyr_ok) {
        if (f->gyr_out_t > SD_C(0.0)) {
            /* after an outage: the low-passed specific force was held in a
             * frame that no longer matches; average it afresh */
            f->gyr_out_t = SD_C(0.0);
            f->acc_t = f->head_var = SD_C(0.0);
            if (acc_ok)
                for (i = 0; i < 3; i++)
                    f->acc_lp[i] = acc[i];
            rest_block_clear(f);
        }
        if (acc_ok)
            rest_detect(f, gyr, acc, dt);
        predict(f, gyr, dt, R);
    } else {
        /* attitude held; no update from samples that cannot be placed */
        flags |= SD_FLAG_BAD_GYRO;
        f->rest = 0;
        f->rest_t = SD_C(0.0);
        hold(f, dt);
        output(f, gyr, 0, dt);
        return flags | (acc_ok ? 0 : SD_FLAG_NO_MEAS);
    }
    if (!acc_ok)
        flags |= SD_FLAG_NO_MEAS;
    if (f->rest)
        flags |= SD_FLAG_REST;

    if (acc_ok) {
        /* The specific force is low-passed in the navigation frame: motion
         * acceleration integrates to a bounded velocity, so its mean over
         * acc_lp_tau is small while gravity stays. u = a_lp / |a_lp| =
         * up e_z + up e_z x dtheta: u_y = up dth_x, u_x = -up dth_y. */
        sd_real an[3], n, dev, r, sig2, g2dt = p->gravity * p->gravity * dt;
        sd_real w0 = SD_C(1.41421356) / p->acc_lp_tau, c2 = SD_C(2.0) * p->acc_lp_zeta * w0;
        rot(R, acc, an);
        sig2 = p->acc_dist * p->acc_dist;
        if (f->rest || dt > SD_C(0.25) * p->acc_lp_tau) {
            /* Restart the low-pass on this sample at rest (what it held from
             * before the rest was seen with the uncorrected attitude) and
             * after a long step (one Euler step over it is unstable). */
            for (i = 0; i < 3; i++) {
                f->acc_n[i] = an[i];
                f->acc_n1[i] = SD_C(0.0);
            }
            for (i = 0; i < 6; i++)
                f->lag[i] = f->lag1[i] = SD_C(0.0);
            f->acc_t = p->acc_lp_tau;
        } else if (f->acc_t < p->acc_lp_tau) {
            /* For the first acc_lp_tau after a (re)start: the plain mean of
             * every sample so far (no single sample is trusted); the motion
             * left in a mean over t is acc_dist acc_lp_tau / t. */
            sd_real k, a2;
            f->acc_t += dt;
            k = dt / f->acc_t;
            for (i = 0; i < 3; i++) {
                f->acc_n[i] += k * (an[i] - f->acc_n[i]);
                f->acc_n1[i] = SD_C(0.0);
            }
            /* lag of a plain mean: E = S - mean(S), S = integral of R */
            for (i = 0; i < 6; i++) {
                f->lag[i] = (SD_C(1.0) - k) * (f->lag[i] + R[i] * dt);
                f->lag1[i] = SD_C(0.0);
            }
            a2 = p->acc_lp_tau / f->acc_t;
            sig2 *= a2 * a2;
            if (sig2 > p->gravity * p->gravity)
                sig2 = p->gravity * p->gravity;
        } else {
            for (i = 0; i < 3; i++) {
                /* 2nd-order low-pass x'' = w0^2 (a - x) - 2 zeta w0 x',
                 * semi-implicit Euler (stable while w0 dt < 1) */
                f->acc_n1[i] += dt * (w0 * w0 * (an[i] - f->acc_n[i]) - c2 * f->acc_n1[i]);
                f->acc_n[i] += dt * f->acc_n1[i];
            }
            /* its lag per unit bias error, rows x, y: E = S - LP(S) with
             * S' = R, the same low-pass: E' = R - Y, Y' = w0^2 E - c2 Y */
            for (i = 0; i < 6; i++) {
                f->lag1[i] += dt * (w0 * w0 * f->lag[i] - c2 * f->lag1[i]);
                f->lag[i] += dt * (R[i] - f->lag1[i]);
            }
        }
        n = SD_SQRT(dot3(f->acc_n, f->acc_n));
        if (f->rest) {
            /* no motion acceleration at rest: the sensor's own noise is all */
            r = p->acc_noise * p->acc_noise / g2dt;
        } else {
            /* the residual motion acceleration, at least | |a_lp| - g |, as
             * white noise of density 2 acc_tau sigma^2 */
            dev = n - p->gravity;
            r = SD_C(2.0) * p->acc_tau * (sig2 + dev * dev) / g2dt;
        }
        if (n > SD_EPS) {
            n = SD_C(1.0) / n;
            update_tilt(f->P, dx, 0, f->lag, f->up * f->acc_n[1] * n, r);
            update_tilt(f->P, dx, 1, f->lag + 3, -f->up * f->acc_n[0] * n, r);
        }
    }

    if (mag_ok) {
        sd_real mn[3], h2, d2, n2, r;
#if SD_MEKF_MAG_OFFSET
        sd_real mc[3];
        if (p->mag_off_rw > SD_C(0.0)) {
            if (sd_magoff_step(&f->mo, mag, dt, p->mag_off_rw, p->mag_dist, p->mag_gate,
                               SD_C(0.5) * p->mag_tau)) {
                /* the field fused changes: its reference is learned afresh and the heading
                 * it gave is no longer trusted */
                f->have_mref = 0;
                if (f->P[IX(2, 2)] < p->heading_init * p->heading_init)
                    f->P[IX(2, 2)] = p->heading_init * p->heading_init;
            }
            if (f->mo.use) {
                for (i = 0; i < 3; i++)
                    mc[i] = mag[i] - f->mo.o[i];
                mag = mc;
            }
        }
#endif
        rot(R, mag, mn);
        h2 = mn[0] * mn[0] + mn[1] * mn[1];
        if (!(h2 > SD_EPS)) {
            flags |= SD_FLAG_REJECTED; /* field vertical: no heading in it */
        } else {
            /* heading of the field: atan2(mn_y, mn_x) = head_ref - dtheta_z */
            sd_real e, nu = wrap_pi(f->head_ref - SD_ATAN2(mn[1], mn[0]));
            int ok;
            if (f->head_free) {
                /* first field after a start without one: heading set from
                 * it, the reference learned from here */
                set_heading(f, nu, f->par.heading_init * f->par.heading_init);
                f->have_mref = 0;
                mag_restart(f, mag);
            } else if (mag_check(f, SD_SQRT(h2), f->up * mn[2], dt, &d2)) {
                nu -= dx[2];
                n2 = p->mag_dist * p->mag_dist * (f->mh_ref * f->mh_ref + f->mv_ref * f->mv_ref);
                ok = SD_C(4.0) * d2 <
                     n2; /* the field agrees with the reference within mag_dist / 2 */
                /* a tilt error turns the vertical field mn_z into the
                 * horizontal plane by mn_z dtheta: the field's deviation
                 * variance grows by mn_z^2 (P_xx + P_yy) */
                n2 += d2 + mn[2] * mn[2] * (f->P[IX(0, 0)] + f->P[IX(1, 1)]);
                r = SD_C(2.0) * p->mag_tau * n2;
                if (f->acc_t < p->acc_lp_tau) {
                    /* While the start's tilt is still being averaged (no
                     * rest yet) the heading is the mean of the field's
                     * headings weighted by their inverse variance r / (h2 dt)
                     * (the update from a heading variance that is unknown,
                     * in closed form, with the exact rotation): a sample seen
                     * through a still unknown tilt counts little, so the
                     * first well-tilted ones set the heading within a
                     * fraction of a second, and the variance of the mean
                     * hands over to the update below when the start ends. */
                    e = f->head_var * dt * h2;
                    if (e > SD_C(0.0)) {
                        sd_real g = SD_C(1.0) / (r + e);
                        nu *= e * g;
                        f->head_var *= r * g;
                    } else {
                        f->head_var = r / (dt * h2);
                    }
                    set_heading(f, nu, f->head_var);
                } else {
                    r /= h2 * dt;
                    /* A persistent heading innovation e (its mean over 1 s)
                 * beyond the field's own heading error (sqrt(n2) / h) is a
                 * heading error the model did not predict (bias step, wrong
                 * start, drift during an outage): the heading variance grows
                 * by e^2 per second, so the consistent field pulls it in
                 * within seconds. */
                    e = f->nu_lp += (nu - f->nu_lp) * dt;
                    e *= e;
                    if (ok && e * h2 > n2 && f->P[IX(2, 2)] < e) {
                        f->P[IX(2, 2)] += e * dt;
                        /* and the gyro bias variance by (e / drift_time)^2 per second,
                         * shared among the body axes by their part of the vertical
                         * (R_z): an unpredicted heading drift means the bias changed.
                         * Opened, the tilt updates relearn its horizontal part too. */
                        if (p->drift_time > SD_C(0.0)) {
                            e *= dt / (p->drift_time * p->drift_time);
                            for (i = 0; i < 3; i++)
                                f->P[IX(3 + i, 3 + i)] += e * R[6 + i] * R[6 + i];
                        }
                    }
                    update_heading(f->P, dx, nu, r);
                }
            } else {
                flags |= SD_FLAG_REJECTED | SD_FLAG_MAG_DIST;
            }
        }
    }

    if (f->rest) {
        /* at rest the gyro measures its bias: z = gyr = b + n, r = N^2 / dt.
         * One axis per sample, in turn: a rest lasts hundreds of samples, and
         * one scalar update instead of three keeps the step in the Uno's
         * cycle budget. */
        sd_real r = p->gyr_noise * p->gyr_noise / dt;
        i = f->rest_axis;
        update_tilt(f->P, dx, 3 + i, NULL, gyr[i] - f->b[i], r);
        f->rest_axis = i == 2 ? 0 : i + 1;
    }

    /* inject: q <- exp(dtheta / 2) (x) q, b <- b + db */
    {
        sd_real dq[4];
        dq[0] = SD_C(1.0);
        dq[1] = SD_C(0.5) * dx[0];
        dq[2] = SD_C(0.5) * dx[1];
        dq[3] = SD_C(0.5) * dx[2];
        sd_quat_mul(dq, f->q, f->q);
        sd_quat_normalize(f->q);
        for (i = 0; i < 3; i++)
            f->b[i] += dx[3 + i];
        /* the filtered specific force follows the corrected frame, and the
         * tilt the corrected bias had added to it over the window (lag db) */
        cross_add(dx, f->acc_n1);
        for (i = 0; i < 2; i++)
            dx[i] += dot3(f->lag + 3 * i, dx + 3);
        cross_add(dx, f->acc_n);
    }
    output(f, gyr, gyr_ok, dt);
    return flags;
}
