/* The one implementation of the paper's two EKFs (internal: the public
 * façades are sd_ekf.h and sd_ekf_rw.h, n = 4 and 7).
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

#include "sd_ekf.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SD_KF_MAX_N 7

/* n = 4 (quaternion) or 7 (+ gyro bias in x[4..6]) throughout. */

/* Checks p (SD_ERR_ARG: see sd_ekf_init), derives m, zeroes x and P and
 * leaves the filter uninitialised. */
int sd_kf_init(int n, sd_real *x, sd_real *P, sd_kf_model *m, int *initialized,
               const sd_ekf_params *p);
/* x = [q0 normalised, 0], P = diag(p0, bias p0_bias); heading_known 0: the
 * heading variance (navigation z) is set to its bound (unknown). */
void sd_kf_reset(int n, sd_real *x, sd_real *P, const sd_kf_model *m, const sd_real q0[4],
                 int heading_known);

/* Measurement update with a measured attitude quaternion z (TRIAD): the
 * innovation is the error quaternion z (x) q^* (z put on q's hemisphere by
 * its scalar part) minus [1 0 0 0], R = diag(r) in that frame (= the paper's
 * R for r = r0 I: the frame is orthonormal). Four exact sequential scalar
 * updates (no matrix inverse), on the upper triangle and mirrored, so P stays
 * exactly symmetric; diagonals are floored so it stays positive.
 * q <- (1 + correction) (x) q, renormalised; the bias states take their
 * additive correction. r: every entry > 0 (inf: that component ignored), or
 * NULL: nothing done, SD_FLAG_REJECTED returned; else 0. */
int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real *r);

/* The covariance in the paper's form (the quaternion's own components in the
 * navigation basis): Pp = T P T^T, T = blockdiag(Q(q), I). */
void sd_kf_paper_cov(int n, const sd_real *x, const sd_real *P, sd_real *Pp);

/* One prediction: eq. 7 exactly, q <- q (x) exp([0, th / 2]), th = (w - b)
 * dt, and eq. 8 in the navigation frame (P <- F P F^T + noise, predict_cov
 * in sd_kf.c), the process noise being m->qd times dt. A gyro sample that is
 * not finite (or whose |w dt| overflows) holds the attitude and grows its
 * variance by m->qgap dt per axis instead (SD_FLAG_BAD_GYRO); a dt <= 0 or
 * not finite changes nothing (SD_FLAG_BAD_DT). The variances are then
 * bounded (attitude 1: |e_v| <= 1; bias 1 (rad/s)^2): one past its bound
 * is brought to it, a bias variance by scaling its row and column (its
 * correlations kept, so the bias stays learnable), an attitude variance, or
 * one that is not a finite positive number, by zeroing them; so a long
 * outage, an ignored axis (r = inf) or an absurd dt can neither grow P past
 * meaning nor overflow it. alone: no update follows, so q is renormalised
 * and P mirrored here. Returns SD_FLAG_* bits. */
int sd_kf_predict(int n, sd_real *x, sd_real *P, const sd_kf_model *m, const sd_real gyr[3],
                  sd_real dt, int alone);

/* One sample: predict, then the measurement: TRIAD (acc, mag), or the tilt
 * from gravity alone (sd_triad_tilt, heading ignored: r_z = inf) when mag is
 * NULL or unusable (SD_FLAG_NO_MAG), or none (SD_FLAG_NO_MEAS). The first
 * usable measurement initialises. With an attitude variance at half its
 * bound or more about an axis the measurement sees (r below that), the
 * attitude first restarts from the measurement. Returns SD_FLAG_* bits. */
int sd_kf_step(int n, sd_real *x, sd_real *P, const sd_kf_model *m, int *initialized,
               const sd_triad_ref *ref, const sd_real gyr[3], const sd_real acc[3],
               const sd_real *mag, sd_real dt);

#ifdef __cplusplus
}
#endif
#endif
