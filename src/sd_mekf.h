/* Multiplicative (error-state) EKF: the recommended filter (docs/filters.md).
 *
 * Nominal state: quaternion q (body -> navigation) and gyro bias b (rad/s).
 * Error state: dx = [dtheta (3, navigation frame), db (3)], 6x6 covariance,
 * true q = exp(dtheta/2) (x) q. In the navigation frame dtheta_x, dtheta_y
 * are tilt and dtheta_z is heading, so the two measurements are decoupled:
 *   - accelerometer: the specific force low-passed in the navigation frame
 *     (motion acceleration averages out, gravity stays; a plain mean over the
 *     first acc_lp_tau), two scalar tilt updates whose H includes the
 *     low-pass lag per unit bias error, so the bias is observable in motion;
 *   - magnetometer: one scalar heading update (H = e3) with no gain on tilt,
 *     so a disturbed field cannot tilt the estimate (Joseph form keeps P
 *     consistent for that gain); heading and bias get their optimal gains;
 *   - at rest: a scalar bias update from the raw gyro (H = e4..e6, one axis
 *     per sample).
 * Measurement variances adapt: | |a_lp| - g | inflates the tilt variance;
 * the field's norm and dip, learned from the data (a tilt-weighted mean at
 * first), gate or inflate the heading update. No magnetometer (NaN or zero):
 * tilt only, heading from the gyro (SD_FLAG_NO_MAG). No gyro: attitude held,
 * P grown by gyr_hold. The output is propagated over the sample timing.
 * Every update is scalar: no matrix inverse (cheap on the ATmega328P). */
#ifndef SD_MEKF_H
#define SD_MEKF_H

#include <stddef.h>

#include "sd_magoff.h"
#include "sd_real.h"
#include "sd_status.h"

/* the online magnetometer offset (sd_magoff.h): on hosts; the Uno has neither the
 * cycles nor the RAM for it */
#ifndef SD_MEKF_MAG_OFFSET
#ifdef __AVR__
#define SD_MEKF_MAG_OFFSET 0
#else
#define SD_MEKF_MAG_OFFSET 1
#endif
#endif

/* rest judged on means over at least SD_MEKF_REST_DT s: above ~300 Hz the noise per
 * sample (which grows with the rate) would otherwise break every rest; at lower rates each
 * sample is its own block (the same test as on the Uno, which has no RAM for the sums) */
#ifndef SD_MEKF_REST_BLOCK
#ifdef __AVR__
#define SD_MEKF_REST_BLOCK 0
#else
#define SD_MEKF_REST_BLOCK 1
#endif
#endif
#define SD_MEKF_REST_DT SD_C(0.003)

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    /* gyro */
    sd_real gyr_noise; /* white-noise density N, rad/s/sqrt(Hz) */
    sd_real gyr_scale; /* scale-factor/misalignment error (fraction): rate noise s |w| */
    sd_real bias_rw;   /* bias random-walk density K, rad/s/sqrt(s) */
    sd_real bias_init; /* initial bias standard deviation, rad/s */
    /* accelerometer: gravity g plus motion acceleration. The specific force
     * is low-passed in the navigation frame (2nd order, acc_lp_tau, damping
     * acc_lp_zeta); what motion acceleration is left (std acc_dist, at least
     * | |a_lp| - g |, correlation time acc_tau) is seen as white noise of
     * density 2 acc_tau acc_dist^2 (m/s^2)^2/Hz. At rest: acc_noise only. */
    sd_real gravity;    /* m/s^2 */
    sd_real acc_noise;  /* sensor white-noise density, m/s^2/sqrt(Hz) */
    sd_real acc_dist;   /* m/s^2 */
    sd_real acc_tau;    /* s */
    sd_real acc_lp_tau; /* s */
    sd_real acc_lp_zeta;
    /* magnetometer: heading noise from field deviations of std mag_dist
     * (fraction of the field) with correlation time mag_tau */
    sd_real mag_dist;     /* fraction of |B| */
    sd_real mag_tau;      /* s */
    sd_real mag_gate;     /* reject when the field's norm deviates by more than this fraction */
    sd_real mag_gate_dip; /* rad, or its dip by more than this (plus 3 tilt std) */
    sd_real mag_ref_tau;  /* s, learning time of the reference field (undisturbed) */
    sd_real mag_new_time; /* s of a consistent new field, while rotating, to adopt it */
    sd_real mag_new_gyr;  /* rad/s, rotation needed to count towards mag_new_time */
    /* rest detection (low-pass tau, thresholds, minimum duration) */
    sd_real rest_tau;  /* s */
    sd_real rest_gyr;  /* rad/s */
    sd_real rest_acc;  /* m/s^2 */
    sd_real rest_time; /* s */
    /* output timing: the state is propagated with the current rate over
     * latency + (sample_delay - 1/2) dt. latency: the sensor's own delay
     * (internal low-pass group delay), s; sample_delay: the delay of a sample
     * within its step, in steps (1/2: the mean over the step, what a chip
     * low-pass at about half the sample rate or an averaging board gives;
     * 0: an instantaneous sample at the step's end). Both 0: the state. */
    sd_real latency;
    sd_real sample_delay;
    /* s: a longer step has no usable rate; the attitude restarts from the
     * next accelerometer + magnetometer pair (bias and field kept) */
    sd_real max_gap;
    /* rad/s: std of the unknown rate while gyro samples are missing (the
     * attitude is held, its variance grows as (gyr_hold t)^2) */
    sd_real gyr_hold;
    /* s: the reference field's norm and dip are first learned over this
     * time, weighting each sample by the tilt certainty; no gating meanwhile */
    sd_real mag_learn_time;
    /* rad/sqrt(s): heading random walk beyond the gyro model (drift about
     * the vertical the bias model does not explain) */
    sd_real head_rw;
    /* initial attitude standard deviations, rad */
    sd_real tilt_init;
    sd_real heading_init;
    /* fraction of |B| per sqrt(s): how fast a body-fixed magnetometer offset may
     * change (a magnet fixed to the sensor); 0: not tracked (always so on the Uno) */
    sd_real mag_off_rw;
    /* s: a persistent heading error e (see docs/filters.md) also grows the gyro bias
     * variance about the vertical by (e / drift_time)^2 per second; 0: heading only */
    sd_real drift_time;
} sd_mekf_params;

typedef struct {
    sd_real q[4];     /* body -> navigation (filter state) */
    sd_real q_out[4]; /* q propagated over par.latency: the estimate to report */
    sd_real b[3];     /* gyro bias, rad/s */
    sd_real up;       /* +1 ENU, -1 NED: sign of the specific force's z at rest */
    sd_real head_ref; /* atan2(y, x) of the reference field's horizontal part */
    /* rest detection */
    sd_real gyr_lp[3], acc_lp[3];
    sd_real acc_n1[3], acc_n[3]; /* specific force low-passed twice, navigation frame */
    /* rows x, y of E = S - LP(S), S the integral of R, and of LP(S)': the
     * tilt a unit bias error has added since the low-pass window (s) */
    sd_real lag[6], lag1[6];
    sd_real rest_t;
    int rest, rest_axis;
#if SD_MEKF_REST_BLOCK
    sd_real rb_g[3], rb_a[3], rb_t; /* the rest test's block: sums of gyr dt, acc dt, and dt */
#endif
    /* magnetic reference, as (horizontal, vertical) components */
    sd_real mh_ref, mv_ref, mh_lp, mv_lp;
    sd_real mh_cand, mv_cand, cand_t;
    sd_real mref_t, mref_w; /* learning time and summed weight of the reference */
    int have_mref, mag_ok;  /* mag_ok: the last field sample agreed with the reference */
    sd_real acc_t; /* s since the low-pass (re)started, up to acc_lp_tau: plain mean until then */
    sd_real gyr_out_t; /* s of the current gyro outage */
    sd_real nu_lp;     /* heading innovation, mean over 1 s, rad */
    sd_real head_var;  /* variance of the start's heading mean, rad^2; 0: no sample yet */
    int head_free;     /* no field seen since the start: heading from the gyro only */
    int restart;       /* restarting after a gap: keep bias and field reference */
    int initialized;
#if SD_MEKF_MAG_OFFSET
    sd_magoff mo;
#endif
    sd_real P[36];      /* 6x6 row-major, symmetric: [dtheta (nav), db] */
    sd_mekf_params par; /* last: sd_mekf_init zeroes everything before it */
} sd_mekf;

void sd_mekf_default_params(sd_mekf_params *p);
/* mag_ref: reference field in the navigation frame (only its horizontal
 * direction is used: it defines north; norm and dip are learned). up: +1 for
 * ENU, -1 for NED. Returns SD_OK, or SD_ERR_ARG for a bad reference, up, or
 * any parameter out of its range (docs/filters.md, settings table). */
int sd_mekf_init(sd_mekf *f, const sd_mekf_params *p, const sd_real mag_ref[3], int up);
/* One sample: predict with gyr over dt, then the updates whose inputs are
 * usable. Returns SD_FLAG_* bits. Uninitialised until the first usable
 * accelerometer sample (gravity-first TRIAD with the field; without one,
 * tilt only and SD_FLAG_NO_MAG: heading from the gyro until a field
 * sample arrives). mag may be NaN (or zero) in any sample: a 6D step. */
int sd_mekf_step(sd_mekf *f, const sd_real gyr[3], const sd_real acc[3], const sd_real mag[3],
                 sd_real dt);

/* What a user reads: the attitude to report [w, x, y, z], body -> navigation, i.e.
 * the state propagated over the output timing (latency, sample_delay), and the
 * gyro bias (rad/s, body frame). The raw filter state (f->q) is not the output.
 * SD_OK, or SD_ERR_NOT_INIT before the first usable sample (identity, zero). */
static inline int sd_mekf_get_quat(const sd_mekf *f, sd_real q[4])
{
    return sd_get_state(f->q_out, f->initialized, 4, SD_C(1.0), q);
}

static inline int sd_mekf_get_bias(const sd_mekf *f, sd_real b[3])
{
    return sd_get_state(f->b, f->initialized, 3, SD_C(0.0), b);
}

#ifdef __cplusplus
}
#endif
#endif
