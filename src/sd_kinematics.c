#include "sd_kinematics.h"
#include "sd_quat.h"

/* cos(a) and sin(a)/|w| for a = |w| dt / 2. Below a = 0.05 (every sample of
 * a normal IMU) the Taylor series is exact to round-off (to a^6 in double,
 * a^4 in float: the next term is below 1e-10) and needs no libm call or
 * division; it also avoids dividing by |w| ~ 0. */
static void half_angle(const sd_real w[3], sd_real dt, sd_real *c, sd_real *s_over_w)
{
    /* the series needs only a^2 = |w|^2 dt^2 / 4: no square root on the hot path */
    sd_real n2 = w[0] * w[0] + w[1] * w[1] + w[2] * w[2];
    sd_real a2 = SD_C(0.25) * n2 * dt * dt;
    if (a2 < SD_C(0.0025)) { /* a < 0.05 */
#ifdef SD_DOUBLE
        *c = 1.0 - a2 * (0.5 - a2 * (1.0 / 24.0 - a2 * (1.0 / 720.0)));
        *s_over_w = 0.5 * dt * (1.0 - a2 * (1.0 / 6.0 - a2 * (1.0 / 120.0 - a2 * (1.0 / 5040.0))));
#else
        *c = 1.0f - a2 * (0.5f - a2 * (1.0f / 24.0f));
        *s_over_w = 0.5f * dt * (1.0f - a2 * (1.0f / 6.0f - a2 * (1.0f / 120.0f)));
#endif
    } else {
        sd_real n = SD_SQRT(n2), a = SD_C(0.5) * n * dt;
        *c = SD_COS(a);
        *s_over_w = SD_SIN(a) / n;
    }
}

void sd_kin_transition(const sd_real w[3], sd_real dt, sd_real A[16])
{
    sd_real c, k;
    sd_real p, q, r;
    half_angle(w, dt, &c, &k);
    p = k * w[0];
    q = k * w[1];
    r = k * w[2];
    /* c I + k Omega(w), Omega as in the paper's eq. 1 (scalar first) */
    A[0] = c;  A[1] = -p; A[2] = -q;  A[3] = -r;
    A[4] = p;  A[5] = c;  A[6] = r;   A[7] = -q;
    A[8] = q;  A[9] = -r; A[10] = c;  A[11] = p;
    A[12] = r; A[13] = q; A[14] = -p; A[15] = c;
}

void sd_kin_delta(const sd_real w[3], sd_real dt, sd_real d[4])
{
    sd_real k;
    half_angle(w, dt, &d[0], &k);
    d[1] = k * w[0];
    d[2] = k * w[1];
    d[3] = k * w[2];
}

void sd_kin_step(sd_real q[4], const sd_real w[3], sd_real dt)
{
    sd_real d[4];
    sd_kin_delta(w, dt, d);
    sd_quat_mul(q, d, q);
    sd_quat_normalize(q);
}

void sd_kin_xi(const sd_real q[4], sd_real Xi[12])
{
    sd_real w = q[0], x = q[1], y = q[2], z = q[3];
    Xi[0] = -x; Xi[1] = -y; Xi[2] = -z;
    Xi[3] = w;  Xi[4] = -z; Xi[5] = y;
    Xi[6] = z;  Xi[7] = w;  Xi[8] = -x;
    Xi[9] = -y; Xi[10] = x; Xi[11] = w;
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
