#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"
#include "sd_status.h"

/* Variance floor: keeps P positive when float32 round-off eats a diagonal. */
#define SD_KF_VAR_FLOOR SD_C(1e-12)

/* Sequential scalar updates, one per quaternion component: with H = [I4 0]
 * and R diagonal this is exactly the joint update of eq. 9-11, but needs no
 * 4x4 inverse or factorisation: four divisions in all, the cheapest form on
 * the Uno's software floats. P is updated on its upper triangle and mirrored
 * (exactly symmetric); each rank-one downdate P_ij -= P_ic P_cj / s is the
 * textbook form. The body is inlined with n fixed (4, 7) so loops unroll. */
SD_HOT_INLINE int quat_update(const int n, sd_real *SD_RESTRICT x, sd_real *SD_RESTRICT P,
                              const sd_real *SD_RESTRICT z, const sd_real *SD_RESTRICT r)
{
    sd_real zz[4], Pc[SD_KF_MAX_N], k[SD_KF_MAX_N];
    int c, i, j;
    for (c = 0; c < 4; c++)
        if (!(r[c] > SD_C(0.0)) || !SD_FINITE(r[c]))
            return -1;
    /* the measured quaternion on the prediction's hemisphere */
    for (c = 0; c < 4; c++)
        zz[c] = z[c];
    sd_quat_align(x, zz);
    for (c = 0; c < 4; c++) {
        const sd_real inv = SD_C(1.0) / (P[c * n + c] + r[c]);
        const sd_real y = zz[c] - x[c];
        for (j = 0; j < n; j++) {
            Pc[j] = P[c * n + j];
            k[j] = Pc[j] * inv;
            x[j] += k[j] * y;
        }
        for (i = 0; i < n; i++) {
            for (j = i; j < n; j++) {
                sd_real v = P[i * n + j] - k[i] * Pc[j];
                P[i * n + j] = v;
                P[j * n + i] = v;
            }
            if (P[i * n + i] < SD_KF_VAR_FLOOR)
                P[i * n + i] = SD_KF_VAR_FLOOR;
        }
    }
    sd_quat_normalize(x);
    return 0;
}

int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4])
{
    if (n == 4)
        return quat_update(4, x, P, z, r);
    if (n == 7)
        return quat_update(7, x, P, z, r);
    if (n < 4 || n > SD_KF_MAX_N)
        return -1;
    return quat_update(n, x, P, z, r);
}

/* P <- (I + dt F) P (I + dt F)^T with F = [1/2 Omega(w), B/dt; 0, 0]: the
 * first-order transition of eq. 8, applied as a congruence so P stays
 * positive (P + G + G^T alone loses it along q, where measurements squeeze
 * the variance to ~0). With G = dt F P (rows 0..3; rows 4.. of F are zero)
 * the qq block gains G + G^T + G (dt F)^T, the q-bias block G. Omega has
 * three entries per row: 3 (+3 with B) products per element, not a dense
 * 4x4 (x7) product. */
SD_HOT_INLINE void cov_step(const int n, sd_real *SD_RESTRICT P, const sd_real h[3],
                            const sd_real *SD_RESTRICT B)
{
    sd_real G[4][SD_KF_MAX_N];
    const sd_real p = h[0], q = h[1], r = h[2];
    int i, j;
    for (j = 0; j < n; j++) {
        const sd_real P0 = P[j], P1 = P[n + j], P2 = P[2 * n + j], P3 = P[3 * n + j];
        G[0][j] = -p * P1 - q * P2 - r * P3;
        G[1][j] = p * P0 + r * P2 - q * P3;
        G[2][j] = q * P0 - r * P1 + p * P3;
        G[3][j] = r * P0 + q * P1 - p * P2;
        if (B) { /* n = 7: three bias states, written out (loops cost on the AVR) */
            const sd_real Q4 = P[4 * n + j], Q5 = P[5 * n + j], Q6 = P[6 * n + j];
            for (i = 0; i < 4; i++)
                G[i][j] += B[3 * i] * Q4 + B[3 * i + 1] * Q5 + B[3 * i + 2] * Q6;
        }
    }
    for (i = 0; i < 4; i++) {
        const sd_real *g = G[i];
        for (j = i; j < 4; j++) {
            /* (G (dt F)^T)_ij, only on the upper triangle */
            sd_real h2 = j == 0   ? -p * g[1] - q * g[2] - r * g[3]
                         : j == 1 ? p * g[0] + r * g[2] - q * g[3]
                         : j == 2 ? q * g[0] - r * g[1] + p * g[3]
                                  : r * g[0] + q * g[1] - p * g[2];
            sd_real v;
            if (B)
                h2 += g[4] * B[3 * j] + g[5] * B[3 * j + 1] + g[6] * B[3 * j + 2];
            v = P[i * n + j] + G[i][j] + G[j][i] + h2;
            P[i * n + j] = v;
            P[j * n + i] = v;
        }
        for (j = 4; j < n; j++) {
            sd_real v = P[i * n + j] + G[i][j];
            P[i * n + j] = v;
            P[j * n + i] = v;
        }
    }
}

void sd_kf_cov_step(int n, sd_real *P, const sd_real w[3], sd_real dt, const sd_real *B)
{
    sd_real h[3];
    h[0] = SD_C(0.5) * dt * w[0];
    h[1] = SD_C(0.5) * dt * w[1];
    h[2] = SD_C(0.5) * dt * w[2];
    /* the two filters of the core: the written-out bias terms assume n = 7 */
    if (n == 4)
        cov_step(4, P, h, 0);
    else if (n == 7)
        cov_step(7, P, h, B);
}

void sd_kf_add_gyro_noise(int n, sd_real *P, const sd_real q[4], const sd_real N[3], sd_real dt)
{
    sd_real Xi[12], XD[12];
    int i, j, k;
    sd_kin_xi(q, Xi);
    for (k = 0; k < 3; k++) {
        const sd_real v = SD_C(0.25) * dt * N[k] * N[k];
        for (i = 0; i < 4; i++)
            XD[i * 3 + k] = Xi[i * 3 + k] * v;
    }
    for (i = 0; i < 4; i++)
        for (j = i; j < 4; j++) {
            sd_real s = XD[i * 3] * Xi[j * 3] + XD[i * 3 + 1] * Xi[j * 3 + 1] +
                        XD[i * 3 + 2] * Xi[j * 3 + 2];
            P[i * n + j] += s;
            if (j != i)
                P[j * n + i] += s;
        }
}

int sd_kf_input_flags(const sd_real gyr[3], sd_real dt)
{
    if (!(SD_FINITE(gyr[0]) && SD_FINITE(gyr[1]) && SD_FINITE(gyr[2])))
        return SD_FLAG_BAD_GYRO;
    if (!(dt > SD_C(0.0)) || !SD_FINITE(dt))
        return SD_FLAG_BAD_DT;
    return 0;
}
