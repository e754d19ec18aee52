/* Kalman-filter building blocks shared by the quaternion-state EKFs.
 *
 * The state's first four entries are the attitude quaternion q (body ->
 * navigation); the augmented filter appends three gyro-bias states. The
 * covariance is held in the estimate's own frame: P describes the error
 * quaternion e = q^* (x) q_true (index 0 its scalar, the radial direction;
 * 1..3 its vector part, half the body-frame attitude error) followed by the
 * additive bias error. This is the paper's covariance in an orthonormal
 * basis that turns with q (P_paper = L(q) P L(q)^T, L(q) the left-product
 * matrix, identity on the bias block; sd_kf_paper_cov): the same filter, but
 * prediction no longer mixes all four quaternion components, process noise is
 * diagonal, and the radial direction decouples. docs/filters.md derives it. */
#ifndef SD_KF_H
#define SD_KF_H

#include "sd_real.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SD_KF_MAX_N 7

/* Covariance prediction over one step, n = 4 (quaternion) or 7 (+ bias), P
 * n x n row-major: P <- F P F^T + diag(0, qd), F = [1 0 0; 0 C -c I; 0 0 I]
 * with C = R(d)^T, d the step's rotation quaternion (sd_kin_delta): the
 * estimate's frame turns exactly, C orthogonal, so P keeps its eigenvalues
 * (no inflation with the rate) and stays positive; c = dt / 2 (a bias error
 * turns the attitude; ignored when n = 4). qd: n - 1 variance increments
 * (vector part, then bias). Other n are ignored. */
void sd_kf_predict_cov(int n, sd_real *P, const sd_real d[4], sd_real c, const sd_real *qd);

/* Measurement update with a measured attitude quaternion z (TRIAD): z is put
 * on q's hemisphere, the innovation is the error quaternion q^* (x) z minus
 * [1 0 0 0], R = diag(r) in that frame (= the paper's R for r = r0 I: the
 * frame is orthonormal). Four exact sequential scalar updates (no matrix
 * inverse), on the upper triangle and mirrored, so P stays exactly symmetric;
 * diagonals are floored so it stays positive. q <- q (x) (1 + correction),
 * renormalised; the bias states take their additive correction. r must
 * pass sd_kf_meas_var_ok (the filters check it once, at init). Returns 0, or
 * -1 for an n other than 4 or 7. */
int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4]);
/* 1 when every r is > 0 (inf allowed: that component is ignored), else 0. */
int sd_kf_meas_var_ok(const sd_real r[4]);

/* The covariance in the paper's form (the quaternion's own components in the
 * navigation basis): Pp = T P T^T, T = blockdiag(L(q), I). n = 4 or 7. */
void sd_kf_paper_cov(int n, const sd_real *x, const sd_real *P, sd_real *Pp);

/* SD_FLAG_BAD_GYRO / SD_FLAG_BAD_DT when this sample cannot be propagated
 * (non-finite rate, dt <= 0 or non-finite), else 0: predict. */
int sd_kf_input_flags(const sd_real gyr[3], sd_real dt);

/* One prediction of the quaternion EKFs (n = 4, or 7 with the bias in
 * x[4..6]): eq. 7 exactly, q <- q (x) exp([0, th / 2]), th = (w - b) dt, and
 * eq. 8 in the estimate's frame (sd_kf_predict_cov), the process noise being
 * qd_rate (n - 1 variances per second) times dt. alone: no update follows,
 * so q is renormalised here and the attitude variances are capped at 1 (|e_v|
 * <= 1: a long outage must not grow P past meaning or overflow it). Returns
 * 0, or SD_FLAG_BAD_GYRO (nothing changed) when |w dt| overflows. */
int sd_kf_predict(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real gyr[3],
                  sd_real dt, int alone);

/* The part of a sample both EKFs share once initialised: predict (unless
 * the gyro sample or dt is unusable), then update with z (NULL: no
 * measurement) when r is not NULL (NULL: rejected). Returns SD_FLAG_* bits. */
int sd_kf_step(int n, sd_real *x, sd_real *P, const sd_real *qd_rate, const sd_real *r,
               const sd_real *z, const sd_real gyr[3], sd_real dt);

#ifdef __cplusplus
}
#endif
#endif
