#include "sd_quat.h"

void sd_quat_identity(sd_real q[4])
{
    q[0] = SD_C(1.0);
    q[1] = q[2] = q[3] = SD_C(0.0);
}

void sd_cross(const sd_real a[3], const sd_real b[3], sd_real o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

void sd_quat_mul(const sd_real a[4], const sd_real b[4], sd_real out[4])
{
    sd_real w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    sd_real x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    sd_real y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    sd_real z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    out[0] = w;
    out[1] = x;
    out[2] = y;
    out[3] = z;
}

void sd_quat_positive(sd_real q[4])
{
    if (q[0] < SD_C(0.0)) {
        q[0] = -q[0];
        q[1] = -q[1];
        q[2] = -q[2];
        q[3] = -q[3];
    }
}

void sd_quat_conj(const sd_real q[4], sd_real out[4])
{
    out[0] = q[0];
    out[1] = -q[1];
    out[2] = -q[2];
    out[3] = -q[3];
}

int sd_quat_normalize(sd_real q[4])
{
    /* Near unit norm (every call after a rotation or an update) the series
     * 1/sqrt(1 + e) = 1 - e/2 + 3e^2/8 leaves |q|^2 - 1 ~ 0.6 e^3, below
     * round-off for |e| under the threshold, without sqrt or division (its
     * first term alone leaves 0.75 e^2, below round-off under fast1: the
     * usual case after an update); farther off, the full normalisation. */
#ifdef SD_DOUBLE
    const sd_real fast = 4e-6, fast1 = 1e-8;
#else
    const sd_real fast = 2e-3f, fast1 = 1e-4f;
#endif
    sd_real s = q[0] * q[0] + q[1] * q[1] + q[2] * q[2] + q[3] * q[3];
    sd_real e = s - SD_C(1.0), a = SD_FABS(e), n;
    if (a < fast1) {
        n = SD_C(1.0) - SD_C(0.5) * e;
    } else if (a < fast) {
        n = SD_C(1.0) - e * (SD_C(0.5) - SD_C(0.375) * e);
    } else {
        n = SD_SQRT(s);
        if (!(n > SD_EPS) || !SD_FINITE(n)) {
            sd_quat_identity(q);
            return SD_ERR_ARG;
        }
        n = SD_C(1.0) / n;
    }
    q[0] *= n;
    q[1] *= n;
    q[2] *= n;
    q[3] *= n;
    return 0;
}

void sd_quat_to_dcm(const sd_real q[4], sd_real R[9])
{
    sd_real w = q[0], x = q[1], y = q[2], z = q[3];
    R[0] = SD_C(1.0) - SD_C(2.0) * (y * y + z * z);
    R[1] = SD_C(2.0) * (x * y - w * z);
    R[2] = SD_C(2.0) * (x * z + w * y);
    R[3] = SD_C(2.0) * (x * y + w * z);
    R[4] = SD_C(1.0) - SD_C(2.0) * (x * x + z * z);
    R[5] = SD_C(2.0) * (y * z - w * x);
    R[6] = SD_C(2.0) * (x * z - w * y);
    R[7] = SD_C(2.0) * (y * z + w * x);
    R[8] = SD_C(1.0) - SD_C(2.0) * (x * x + y * y);
}

void sd_quat_rotate(const sd_real q[4], const sd_real v[3], sd_real out[3])
{
    sd_real R[9];
    sd_real a = v[0], b = v[1], c = v[2];
    sd_quat_to_dcm(q, R);
    out[0] = R[0] * a + R[1] * b + R[2] * c;
    out[1] = R[3] * a + R[4] * b + R[5] * c;
    out[2] = R[6] * a + R[7] * b + R[8] * c;
}

void sd_dcm_to_quat_raw(const sd_real R[9], sd_real q[4])
{
    /* Shepperd: pivot on the largest of w, x, y, z so we never divide by a
     * small number (the paper's eq. 2 divides by q4 and fails near 180 deg). */
    sd_real tr = R[0] + R[4] + R[8];
    sd_real h, k;
    if (tr >= R[0] && tr >= R[4] && tr >= R[8]) {
        h = SD_SQRT(SD_C(1.0) + tr); /* 2w */
        k = SD_C(0.5) / h;
        q[0] = SD_C(0.5) * h;
        q[1] = (R[7] - R[5]) * k;
        q[2] = (R[2] - R[6]) * k;
        q[3] = (R[3] - R[1]) * k;
    } else if (R[0] >= R[4] && R[0] >= R[8]) {
        h = SD_SQRT(SD_C(1.0) + R[0] - R[4] - R[8]); /* 2x */
        k = SD_C(0.5) / h;
        q[0] = (R[7] - R[5]) * k;
        q[1] = SD_C(0.5) * h;
        q[2] = (R[1] + R[3]) * k;
        q[3] = (R[2] + R[6]) * k;
    } else if (R[4] >= R[8]) {
        h = SD_SQRT(SD_C(1.0) + R[4] - R[0] - R[8]); /* 2y */
        k = SD_C(0.5) / h;
        q[0] = (R[2] - R[6]) * k;
        q[1] = (R[1] + R[3]) * k;
        q[2] = SD_C(0.5) * h;
        q[3] = (R[5] + R[7]) * k;
    } else {
        h = SD_SQRT(SD_C(1.0) + R[8] - R[0] - R[4]); /* 2z */
        k = SD_C(0.5) / h;
        q[0] = (R[3] - R[1]) * k;
        q[1] = (R[2] + R[6]) * k;
        q[2] = (R[5] + R[7]) * k;
        q[3] = SD_C(0.5) * h;
    }
    sd_quat_positive(q);
}

void sd_dcm_to_quat(const sd_real R[9], sd_real q[4])
{
    sd_dcm_to_quat_raw(R, q);
    sd_quat_normalize(q); /* |q| = 1 up to round-off: the cheap path */
}

void sd_quat_to_euler(const sd_real q[4], sd_real *roll, sd_real *pitch, sd_real *yaw)
{
    /* From the matrix entries: pitch from atan2(sin, cos) rather than asin
     * (exact near +-90 deg and never asin(>1)). At gimbal lock (cos pitch below
     * ~sqrt(eps)) roll and yaw are not separable: roll := 0, yaw takes all. */
#ifdef SD_DOUBLE
    const sd_real lock = 1e-7;
#else
    const sd_real lock = 1e-3f;
#endif
    sd_real R[9], c;
    sd_quat_to_dcm(q, R);
    c = SD_SQRT(R[0] * R[0] + R[3] * R[3]);
    *pitch = SD_ATAN2(-R[6], c);
    if (c > lock) {
        *roll = SD_ATAN2(R[7], R[8]);
        *yaw = SD_ATAN2(R[3], R[0]);
    } else {
        *roll = SD_C(0.0);
        *yaw = SD_ATAN2(-R[1], R[4]);
    }
}

void sd_euler_to_quat(sd_real roll, sd_real pitch, sd_real yaw, sd_real q[4])
{
    sd_real cr = SD_COS(roll * SD_C(0.5)), sr = SD_SIN(roll * SD_C(0.5));
    sd_real cp = SD_COS(pitch * SD_C(0.5)), sp = SD_SIN(pitch * SD_C(0.5));
    sd_real cy = SD_COS(yaw * SD_C(0.5)), sy = SD_SIN(yaw * SD_C(0.5));
    q[0] = cr * cp * cy + sr * sp * sy;
    q[1] = sr * cp * cy - cr * sp * sy;
    q[2] = cr * sp * cy + sr * cp * sy;
    q[3] = cr * cp * sy - sr * sp * cy;
}

int sd_quat_align(const sd_real a[4], sd_real b[4])
{
    if (a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3] < SD_C(0.0)) {
        b[0] = -b[0];
        b[1] = -b[1];
        b[2] = -b[2];
        b[3] = -b[3];
        return 1;
    }
    return 0;
}
