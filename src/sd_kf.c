#include "sd_kf.h"
#include "sd_kinematics.h"
#include "sd_quat.h"

/* Variance floor: keeps P positive when float32 round-off eats a diagonal. */
#define SD_KF_VAR_FLOOR SD_C(1e-12)

int sd_kf_quat_update(int n, sd_real *x, sd_real *P, const sd_real z[4], const sd_real r[4])
{
    sd_real L[10]; /* Cholesky factor of S, packed lower triangle */
    sd_real K[SD_KF_MAX_N * 4], Pt[4 * SD_KF_MAX_N], y[4], zz[4];
    int i, j, k;

    /* S = P[0:4,0:4] + R = L L^T */
    for (i = 0; i < 4; i++) {
        for (j = 0; j <= i; j++) {
            sd_real s = P[i * n + j] + (i == j ? r[i] : SD_C(0.0));
            for (k = 0; k < j; k++)
                s -= L[i * (i + 1) / 2 + k] * L[j * (j + 1) / 2 + k];
            if (i == j) {
                if (!(s > SD_C(0.0)))
                    return -1;
                L[i * (i + 1) / 2 + i] = SD_SQRT(s);
            } else {
                L[i * (i + 1) / 2 + j] = s / L[j * (j + 1) / 2 + j];
            }
        }
    }
    /* Row i of K solves S K_i^T = P[0:4, i] (P and S symmetric). */
    for (i = 0; i < n; i++) {
        sd_real v[4];
        for (j = 0; j < 4; j++) {
            sd_real s = P[j * n + i];
            for (k = 0; k < j; k++)
                s -= L[j * (j + 1) / 2 + k] * v[k];
            v[j] = s / L[j * (j + 1) / 2 + j];
        }
        for (j = 3; j >= 0; j--) {
            sd_real s = v[j];
            for (k = j + 1; k < 4; k++)
                s -= L[k * (k + 1) / 2 + j] * v[k];
            v[j] = s / L[j * (j + 1) / 2 + j];
        }
        for (j = 0; j < 4; j++)
            K[i * 4 + j] = v[j];
    }
    /* innovation with the measured quaternion on the prediction's hemisphere */
    for (j = 0; j < 4; j++)
        zz[j] = z[j];
    sd_quat_align(x, zz);
    for (j = 0; j < 4; j++)
        y[j] = zz[j] - x[j];
    for (i = 0; i < n; i++)
        x[i] += K[i * 4] * y[0] + K[i * 4 + 1] * y[1] + K[i * 4 + 2] * y[2] + K[i * 4 + 3] * y[3];
    /* P <- P - K P[0:4,:] (= P - K S K^T), upper triangle, mirrored */
    for (k = 0; k < 4; k++)
        for (j = 0; j < n; j++)
            Pt[k * n + j] = P[k * n + j];
    for (i = 0; i < n; i++) {
        for (j = i; j < n; j++) {
            sd_real s = P[i * n + j];
            for (k = 0; k < 4; k++)
                s -= K[i * 4 + k] * Pt[k * n + j];
            if (i == j && s < SD_KF_VAR_FLOOR)
                s = SD_KF_VAR_FLOOR;
            P[i * n + j] = s;
            P[j * n + i] = s;
        }
    }
    sd_quat_normalize(x);
    return 0;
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
