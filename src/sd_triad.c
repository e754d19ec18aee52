#include "sd_triad.h"
#include "sd_quat.h"

static void cross(const sd_real a[3], const sd_real b[3], sd_real o[3])
{
    o[0] = a[1] * b[2] - a[2] * b[1];
    o[1] = a[2] * b[0] - a[0] * b[2];
    o[2] = a[0] * b[1] - a[1] * b[0];
}

static sd_real norm3(const sd_real v[3])
{
    return SD_SQRT(v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
}

/* Builds the orthonormal triad (columns t1 t2 t3 of T) from two vectors.
 * Balanced:      t1 = (u1+u2)/|.|, t2 = (u2-u1)/|.|, t3 = t1 x t2 (eq. 4)
 * Gravity-first: t1 = u1, t2 = u1 x u2 / |.|, t3 = t1 x t2 */
static int make_triad(const sd_real v1[3], const sd_real v2[3], sd_triad_method m, sd_real min_sin,
                      sd_real T[9])
{
    sd_real u1[3], u2[3], t1[3], t2[3], t3[3], n1, n2, n;
    int i;
    for (i = 0; i < 3; i++)
        if (!SD_FINITE(v1[i]) || !SD_FINITE(v2[i]))
            return SD_ERR_NAN;
    n1 = norm3(v1);
    n2 = norm3(v2);
    if (!(n1 > SD_EPS))
        return SD_ERR_ZERO_ACC;
    if (!(n2 > SD_EPS))
        return SD_ERR_ZERO_MAG;
    n1 = SD_C(1.0) / n1;
    n2 = SD_C(1.0) / n2;
    for (i = 0; i < 3; i++) {
        u1[i] = v1[i] * n1;
        u2[i] = v2[i] * n2;
    }
    cross(u1, u2, t3);
    n = t3[0] * t3[0] + t3[1] * t3[1] + t3[2] * t3[2]; /* sin^2 of the angle */
    if (!(n > min_sin * min_sin))
        return SD_ERR_PARALLEL;
    if (m == SD_TRIAD_BALANCED) {
        for (i = 0; i < 3; i++) {
            t1[i] = u2[i] + u1[i];
            t2[i] = u2[i] - u1[i];
        }
        n = SD_C(1.0) / norm3(t1);
        n2 = SD_C(1.0) / norm3(t2);
        for (i = 0; i < 3; i++) {
            t1[i] *= n;
            t2[i] *= n2;
        }
    } else {
        n = SD_C(1.0) / SD_SQRT(n);
        for (i = 0; i < 3; i++) {
            t1[i] = u1[i];
            t2[i] = t3[i] * n;
        }
    }
    cross(t1, t2, t3);
    for (i = 0; i < 3; i++) {
        T[3 * i + 0] = t1[i];
        T[3 * i + 1] = t2[i];
        T[3 * i + 2] = t3[i];
    }
    return SD_OK;
}

void sd_frame_acc_ref(sd_frame frame, sd_real out[3])
{
    out[0] = SD_C(0.0);
    out[1] = SD_C(0.0);
    out[2] = frame == SD_FRAME_ENU ? SD_C(1.0) : SD_C(-1.0);
}

int sd_triad_ref_init(sd_triad_ref *ref, const sd_real acc_ref[3], const sd_real mag_ref[3],
                      sd_triad_method method)
{
    if (method != SD_TRIAD_BALANCED && method != SD_TRIAD_GRAVITY_FIRST)
        return SD_ERR_ARG;
    ref->method = method;
    ref->min_sin = SD_C(1e-3); /* ~0.06 deg between the observations */
    return make_triad(acc_ref, mag_ref, method, ref->min_sin, ref->M);
}

int sd_triad_dcm(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3], sd_real R[9])
{
    sd_real B[9];
    int i, j, st = make_triad(acc, mag, ref->method, ref->min_sin, B);
    if (st != SD_OK)
        return st;
    /* R = M B^T maps body triad onto reference triad: v_nav = R v_body */
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++)
            R[3 * i + j] = ref->M[3 * i] * B[3 * j] + ref->M[3 * i + 1] * B[3 * j + 1] +
                           ref->M[3 * i + 2] * B[3 * j + 2];
    return SD_OK;
}

int sd_triad(const sd_triad_ref *ref, const sd_real acc[3], const sd_real mag[3], sd_real q[4])
{
    sd_real R[9];
    int st = sd_triad_dcm(ref, acc, mag, R);
    if (st != SD_OK)
        return st;
    sd_dcm_to_quat(R, q);
    return SD_OK;
}
