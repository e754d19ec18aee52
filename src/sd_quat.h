/* Quaternion algebra. Convention (docs/conventions.md): Hamilton product,
 * scalar first q = [w, x, y, z], q rotates body -> navigation frame:
 * v_nav = q (x) [0, v_body] (x) q*. */
#ifndef SD_QUAT_H
#define SD_QUAT_H

#include "sd_real.h"
#include "sd_status.h"

#ifdef __cplusplus
extern "C" {
#endif

/* o = a x b (o must not alias a or b) */
void sd_cross(const sd_real a[3], const sd_real b[3], sd_real o[3]);
void sd_quat_identity(sd_real q[4]);
/* out = a (x) b; out may alias a or b */
void sd_quat_mul(const sd_real a[4], const sd_real b[4], sd_real out[4]);
void sd_quat_conj(const sd_real q[4], sd_real out[4]);
/* q or -q, whichever has w >= 0 (the same attitude), in place */
void sd_quat_positive(sd_real q[4]);
/* Normalises in place; SD_OK, or SD_ERR_ARG (q set to identity) when |q| is 0/NaN */
int sd_quat_normalize(sd_real q[4]);
/* v_nav = R(q) v_body */
void sd_quat_rotate(const sd_real q[4], const sd_real v[3], sd_real out[3]);
/* R (row-major 3x3) such that v_nav = R v_body */
void sd_quat_to_dcm(const sd_real q[4], sd_real R[9]);
/* Largest-pivot (Shepperd) conversion: robust at every angle, w >= 0 */
void sd_dcm_to_quat(const sd_real R[9], sd_real q[4]);
/* The same without the final renormalisation, for a matrix orthonormal to
 * round-off (a TRIAD triad): |q| = 1 to round-off. */
void sd_dcm_to_quat_raw(const sd_real R[9], sd_real q[4]);
/* ZYX (yaw-pitch-roll) Euler angles in rad, R = Rz(yaw) Ry(pitch) Rx(roll) */
void sd_quat_to_euler(const sd_real q[4], sd_real *roll, sd_real *pitch, sd_real *yaw);
void sd_euler_to_quat(sd_real roll, sd_real pitch, sd_real yaw, sd_real q[4]);
/* Flips b's sign when it is on the other hemisphere than a (q and -q are the
 * same attitude; an update must compare like with like). Returns 1 if flipped. */
int sd_quat_align(const sd_real a[4], sd_real b[4]);

#ifdef __cplusplus
}
#endif
#endif
