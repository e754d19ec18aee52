#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"
#include "sd_status.h"

/* Variance floor: keeps P positive when float32 round-off eats a diagonal. */
#define SD_KF_VAR_FLOOR SD_C(1e-12)

/* The body is inlined into two callers with n fixed (4 and 7) so the
 * compiler unrolls every loop: the update is the hot path of both EKFs.
 * With S = P[0:4,0:4] + R = L L^T and W = L^-1 P[0:4,:] (4 x n):
 *   K = W^T L^-1,  x += W^T (L^-1 y),  P -= W^T W,
 * which is the textbook update without forming K or a back-substitution,
 * and P stays exactly symmetric. */
SD_HOT_INLINE int quat_update(const int n, sd_real *SD_RESTRICT x, sd_real *SD_RESTRICT P,
                              const sd_real *SD_RESTRICT z, const sd_real *SD_RESTRICT r)
{
    sd_real L[4][4];
    sd_real id[4] = {0, 0, 0, 0}; /* 1 / L[j][j]: one division per pivot */
    sd_real W[4][SD_KF_MAX_N], u[4], zz[4];
    int i, j, k;

    for (i = 0; i < 4; i++) {
        for (j = 0; j <= i; j++) {
            sd_real s = P[i * n + j] + (i == j ? r[i] : SD_C(0.0));
            for (k = 0; k < j; k++)
                s -= L[i][k] * L[j][k];
            if (i == j) {
                if (!(s > SD_C(0.0)))
                    return -1;
                L[i][i] = SD_SQRT(s);
                id[i] = SD_C(1.0) / L[i][i];
            } else {
                L[i][j] = s * id[j];
            }
        }
    }
    /* innovation with the measured quaternion on the prediction's hemisphere */
    for (j = 0; j < 4; j++)
        zz[j] = z[j];
    sd_quat_align(x, zz);
    /* forward substitutions: W = L^-1 P[0:4,:], u = L^-1 (z - x) */
    for (i = 0; i < 4; i++) {
        sd_real s = zz[i] - x[i];
        for (k = 0; k < i; k++)
            s -= L[i][k] * u[k];
        u[i] = s * id[i];
        for (j = 0; j < n; j++) {
            s = P[i * n + j];
            for (k = 0; k < i; k++)
                s -= L[i][k] * W[k][j];
            W[i][j] = s * id[i];
        }
    }
    for (j = 0; j < n; j++)
        x[j] += W[0][j] * u[0] + W[1][j] * u[1] + W[2][j] * u[2] + W[3][j] * u[3];
    for (i = 0; i < n; i++) {
        for (j = i; j < n; j++) {
            sd_real s = P[i * n + j] -
                        (W[0][i] * W[0][j] + W[1][i] * W[1][j] + W[2][i] * W[2][j] + W[3][i] * W[3][j]);
            P[i * n + j] = s;
            P[j * n + i] = s;
        }
        if (P[i * n + i] < SD_KF_VAR_FLOOR)
            P[i * n + i] = SD_KF_VAR_FLOOR;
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

void sd_kf_congruence4(const sd_real A[16], const sd_real P[16], sd_real out[16])
{
    sd_real AP[16];
    int i, j, k;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++) {
            sd_real s = SD_C(0.0);
            for (k = 0; k < 4; k++)
                s += A[i * 4 + k] * P[k * 4 + j];
            AP[i * 4 + j] = s;
        }
    for (i = 0; i < 4; i++)
        for (j = i; j < 4; j++) {
            sd_real s = SD_C(0.0);
            for (k = 0; k < 4; k++)
                s += AP[i * 4 + k] * A[j * 4 + k];
            out[i * 4 + j] = s;
            out[j * 4 + i] = s;
        }
}

void sd_kf_add_gyro_noise(int n, sd_real *P, const sd_real q[4], const sd_real N[3], sd_real dt)
{
    sd_real Xi[12], v[3];
    int i, j;
    for (j = 0; j < 3; j++)
        v[j] = SD_C(0.25) * dt * N[j] * N[j];
    sd_kin_xi(q, Xi);
    for (i = 0; i < 4; i++)
        for (j = i; j < 4; j++) {
            sd_real s = Xi[i * 3] * v[0] * Xi[j * 3] + Xi[i * 3 + 1] * v[1] * Xi[j * 3 + 1] +
                        Xi[i * 3 + 2] * v[2] * Xi[j * 3 + 2];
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
