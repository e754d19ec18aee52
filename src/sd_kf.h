/* Kalman-filter building blocks shared by the quaternion-state EKFs.
 *
 * The state's first four entries are the attitude quaternion q (body ->
 * navigation); the augmented filter appends three gyro-bias states. The
 * covariance is held in the navigation frame: P describes the error
 * quaternion e = q_true (x) q^* (index 0 its scalar, the radial direction;
 * 1..3 its vector part, half the attitude error about the navigation axes)
 * followed by the additive bias error (body frame). This is the paper's
 * covariance in an orthonormal basis (P_paper = T P T^T, T = blockdiag(Q(q),
 * I), Q(q) e = e (x) q the right-product matrix; sd_kf_paper_cov): the same
 * filter, but a rotation of the estimate leaves P alone (only the body-frame
 * gyro noise is rotated into the navigation frame), and the radial direction
 * decouples. docs/filters.md derives it. */
#ifndef SD_KF_H
#define SD_KF_H

#include "sd_real.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SD_KF_MAX_N 7

/* Measurement update with a measured attitude quaternion z (TRIAD): the
 * innovation is the error quaternion z (x) q^* (z put on q's hemisphere by
 * its scalar part) minus [1 0 0 0], R = diag(r) in that frame (= the paper's
 * R for r = r0 I: the frame is orthonormal). Four exact sequential scalar
 * updates (no matrix inverse), on the upper triangle and mirrored, so P stays
 * exactly symmetric; diagonals are floored so it stays positive.
 * q <- (1 + correction) (x) q, renormalised; the bias states take their
 * additive correction. r must pass sd_kf_meas_var_ok (the filters check it
 * once, at init). Returns 0, or -1 for an n other than 4 or 7. */
int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4]);
/* 1 when every r is > 0 (inf allowed: that component is ignored), else 0. */
int sd_kf_meas_var_ok(const sd_real r[4]);

/* The covariance in the paper's form (the quaternion's own components in the
 * navigation basis): Pp = T P T^T, T = blockdiag(Q(q), I). n = 4 or 7. */
void sd_kf_paper_cov(int n, const sd_real *x, const sd_real *P, sd_real *Pp);

/* SD_FLAG_BAD_GYRO / SD_FLAG_BAD_DT when this sample cannot be propagated
 * (non-finite rate, dt <= 0 or non-finite), else 0: predict. */
int sd_kf_input_flags(const sd_real gyr[3], sd_real dt);

/* One prediction of the quaternion EKFs (n = 4, or 7 with the bias in
 * x[4..6]): eq. 7 exactly, q <- q (x) exp([0, th / 2]), th = (w - b) dt, and
 * eq. 8 in the navigation frame (P <- F P F^T + noise, predict_cov in
 * sd_kf.c), the process noise being qd_rate (n - 1 variances per second)
 * times dt. The variances are then
 * bounded (attitude 1: |e_v| <= 1; bias 1 (rad/s)^2): one past its bound
 * is brought to it, a bias variance by scaling its row and column (its
 * correlations kept, so the bias stays learnable), an attitude variance, or
 * one that is not a finite positive number, by zeroing them; so a long
 * outage, an ignored axis (r = inf) or an absurd dt can neither grow P past
 * meaning nor overflow it. alone: no update follows, so q is renormalised
 * and P mirrored here. Returns 0, or SD_FLAG_BAD_GYRO (nothing changed) when
 * |w dt| overflows. */
int sd_kf_predict(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real gyr[3],
                  sd_real dt, int alone);

/* The part of a sample both EKFs share once initialised: predict (unless
 * the gyro sample or dt is unusable), then update with z (NULL: no
 * measurement) when r is not NULL (NULL: rejected); with every attitude
 * variance at half its bound or more and r[1..3] below that (no ignored
 * axis), the attitude first restarts from z. Returns SD_FLAG_* bits. */
int sd_kf_step(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real *r,
               const sd_real *z, const sd_real gyr[3], sd_real dt);

#ifdef __cplusplus
}
#endif
#endif
