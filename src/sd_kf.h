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
 * row-major, R = diag(r). z is sign-aligned with x first. The update is done
 * as four exact sequential scalar updates on the upper triangle, mirrored, so
 * P stays exactly symmetric; diagonals are floored so it stays positive. The
 * quaternion is renormalised. Returns 0, or -1 when r is not positive
 * (nothing changed). */
int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4]);

/* Covariance prediction of the quaternion EKFs, paper eq. 8 integrated over
 * one step: P += dt (F P + P F^T) with F = [1/2 Omega(w)  B/dt; 0  0] (n x n,
 * first four states the quaternion). B (4 x (n-4), row-major, already times
 * dt) couples the extra states (gyro bias: B = -dt/2 Xi(q)); NULL when n = 4.
 * Uses P as it was (F at the last estimate, as eq. 8 says). n is 4 (no B) or
 * 7 (three bias states); other sizes are ignored. */
void sd_kf_cov_step(int n, sd_real *P, const sd_real w[3], sd_real dt, const sd_real *B);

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
