/* Kalman-filter building blocks shared by the quaternion-state EKFs. */
#ifndef SD_KF_H
#define SD_KF_H

#include "sd_real.h"

#ifdef __cplusplus
extern "C" {
#endif

#define SD_KF_MAX_N 7

/* Measurement update for a state whose first four entries are a quaternion
 * observed directly (H = [I4 0], paper eq. 9-11), n <= SD_KF_MAX_N, P n x n
 * row-major. z is sign-aligned with x first. P is updated as P - K S K^T on
 * its upper triangle and mirrored, so it stays exactly symmetric; diagonals
 * are floored so it stays positive. The quaternion is renormalised.
 * Returns 0, or -1 when S is not positive definite (nothing changed). */
int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4]);

/* out = A P A^T (4x4, row-major, P symmetric); computes the upper triangle
 * and mirrors it. out must not alias P. */
void sd_kf_congruence4(const sd_real A[16], const sd_real P[16], sd_real out[16]);

/* Quaternion process noise over dt for a gyro white-noise density N (rad/s/
 * sqrt(Hz)) per axis: Qd = dt/4 Xi(q) diag(N^2) Xi(q)^T, added to P (n x n,
 * leading 4x4 block). */
void sd_kf_add_gyro_noise(int n, sd_real *P, const sd_real q[4], const sd_real N[3], sd_real dt);

/* SD_FLAG_BAD_GYRO / SD_FLAG_BAD_DT when this sample cannot be propagated
 * (non-finite rate, dt <= 0 or non-finite), else 0: predict. */
int sd_kf_input_flags(const sd_real gyr[3], sd_real dt);

#ifdef __cplusplus
}
#endif
#endif
