#include "sd_kinematics.h"
#include "sd_quat.h"

/* cos(a) and sin(a)/(2a) for a = |th| / 2, th = w dt the rotation vector of
 * the step. Below a = 0.05 (every sample of a normal IMU) the Taylor series
 * is exact to round-off (to a^8 in double, a^4 in float: the next terms are
 * below 1e-19 and 1e-10; in float a^2 suffices below a = 0.016, 1.3 rad/s at
 * 40 Hz) and needs no libm call or division; it also avoids dividing by
 * |th| ~ 0. */
static void half_angle(const sd_real th[3], sd_real *c, sd_real *k)
{
    /* the series needs only t2 = |th|^2 = 4 a^2: no square root on the hot path */
    sd_real t2 = th[0] * th[0] + th[1] * th[1] + th[2] * th[2];
    if (t2 < SD_C(0.01)) { /* a < 0.05 */
#ifdef SD_DOUBLE
        *c = 1.0 -
             t2 * (1.0 / 8.0 - t2 * (1.0 / 384.0 - t2 * (1.0 / 46080.0 - t2 * (1.0 / 10321920.0))));
        *k = 0.5 - t2 * (1.0 / 48.0 -
                         t2 * (1.0 / 3840.0 - t2 * (1.0 / 645120.0 - t2 * (1.0 / 185794560.0))));
#else
        if (t2 < 1e-3f) { /* a < 0.016: the a^4 terms are below 3e-9 */
            *c = 1.0f - t2 * (1.0f / 8.0f);
            *k = 0.5f - t2 * (1.0f / 48.0f);
        } else {
            *c = 1.0f - t2 * (1.0f / 8.0f - t2 * (1.0f / 384.0f));
            *k = 0.5f - t2 * (1.0f / 48.0f - t2 * (1.0f / 3840.0f));
        }
#endif
    } else {
        sd_real a = SD_C(0.5) * SD_SQRT(t2);
        *c = SD_COS(a);
        *k = SD_C(0.5) * SD_SIN(a) / a;
    }
}

void sd_kin_transition(const sd_real w[3], sd_real dt, sd_real A[16])
{
    sd_real c, k, th[3];
    sd_real p, q, r;
    th[0] = w[0] * dt;
    th[1] = w[1] * dt;
    th[2] = w[2] * dt;
    half_angle(th, &c, &k);
    p = k * th[0];
    q = k * th[1];
    r = k * th[2];
    /* c I + k Omega(w), Omega as in the paper's eq. 1 (scalar first) */
    A[0] = c;
    A[1] = -p;
    A[2] = -q;
    A[3] = -r;
    A[4] = p;
    A[5] = c;
    A[6] = r;
    A[7] = -q;
    A[8] = q;
    A[9] = -r;
    A[10] = c;
    A[11] = p;
    A[12] = r;
    A[13] = q;
    A[14] = -p;
    A[15] = c;
}

void sd_kin_delta(const sd_real th[3], sd_real d[4])
{
    sd_real k;
    half_angle(th, &d[0], &k);
    d[1] = k * th[0];
    d[2] = k * th[1];
    d[3] = k * th[2];
}

void sd_kin_step(sd_real q[4], const sd_real w[3], sd_real dt)
{
    sd_real d[4], th[3];
    th[0] = w[0] * dt;
    th[1] = w[1] * dt;
    th[2] = w[2] * dt;
    sd_kin_delta(th, d);
    sd_quat_mul(q, d, q);
    sd_quat_normalize(q);
}

void sd_kin_xi(const sd_real q[4], sd_real Xi[12])
{
    sd_real w = q[0], x = q[1], y = q[2], z = q[3];
    Xi[0] = -x;
    Xi[1] = -y;
    Xi[2] = -z;
    Xi[3] = w;
    Xi[4] = -z;
    Xi[5] = y;
    Xi[6] = z;
    Xi[7] = w;
    Xi[8] = -x;
    Xi[9] = -y;
    Xi[10] = x;
    Xi[11] = w;
}

void sd_gyro_init(sd_gyro *g)
{
    sd_quat_identity(g->q);
    g->initialized = 0;
}

void sd_gyro_set(sd_gyro *g, const sd_real q0[4])
{
    g->q[0] = q0[0];
    g->q[1] = q0[1];
    g->q[2] = q0[2];
    g->q[3] = q0[3];
    sd_quat_normalize(g->q);
    g->initialized = 1;
}
