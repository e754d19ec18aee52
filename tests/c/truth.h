/* Reference attitude for the filter tests, in double whatever sd_real is:
 * exact integration of a smooth body rate given by the test, the body-frame
 * view of a navigation-frame vector with white noise, and the level samples
 * the batch tests start from. */
#ifndef TRUTH_H
#define TRUTH_H

#include <math.h>

#include "check.h"
#include "sd_triad.h"

typedef struct {
    double q[4]; /* body -> navigation */
    double t;
} truth;

typedef void (*truth_rate_fn)(double t, double w[3]);

static inline void truth_qmul(const double a[4], const double b[4], double o[4])
{
    double w = a[0] * b[0] - a[1] * b[1] - a[2] * b[2] - a[3] * b[3];
    double x = a[0] * b[1] + a[1] * b[0] + a[2] * b[3] - a[3] * b[2];
    double y = a[0] * b[2] - a[1] * b[3] + a[2] * b[0] + a[3] * b[1];
    double z = a[0] * b[3] + a[1] * b[2] - a[2] * b[1] + a[3] * b[0];
    o[0] = w, o[1] = x, o[2] = y, o[3] = z;
}

/* Advances s by dt at the mid-step rate (what a gyro averages over the step),
 * returned in w. */
static inline void truth_step(truth *s, double dt, double w[3], truth_rate_fn rate)
{
    double n, a, k, d[4];
    rate(s->t + 0.5 * dt, w);
    n = sqrt(w[0] * w[0] + w[1] * w[1] + w[2] * w[2]);
    a = 0.5 * n * dt;
    k = n > 0 ? sin(a) / n : 0.5 * dt;
    d[0] = cos(a), d[1] = k * w[0], d[2] = k * w[1], d[3] = k * w[2];
    truth_qmul(s->q, d, s->q);
    n = sqrt(s->q[0] * s->q[0] + s->q[1] * s->q[1] + s->q[2] * s->q[2] + s->q[3] * s->q[3]);
    s->q[0] /= n, s->q[1] /= n, s->q[2] /= n, s->q[3] /= n;
    s->t += dt;
}

/* out = R(q)^T v + sigma * N(0, 1) per axis: what a sensor at attitude q reads */
static inline void truth_body_vec(const double q[4], const double v[3], double sigma,
                                  sd_real out[3])
{
    double w = q[0], x = q[1], y = q[2], z = q[3], R[9];
    int i;
    R[0] = 1 - 2 * (y * y + z * z), R[1] = 2 * (x * y - w * z), R[2] = 2 * (x * z + w * y);
    R[3] = 2 * (x * y + w * z), R[4] = 1 - 2 * (x * x + z * z), R[5] = 2 * (y * z - w * x);
    R[6] = 2 * (x * z - w * y), R[7] = 2 * (y * z + w * x), R[8] = 1 - 2 * (x * x + y * y);
    for (i = 0; i < 3; i++)
        out[i] =
            (sd_real)(R[i] * v[0] + R[3 + i] * v[1] + R[6 + i] * v[2] + sigma * check_normal());
}

/* n samples of a level sensor facing north in NED (acc [0, 0, -9.81],
 * mag [20, 0, 45]) and the TRIAD reference they match: the batch tests' base
 * that they then spoil sample by sample. */
static inline void truth_level_samples(sd_triad_ref *ref, int n, sd_real *acc, sd_real *mag)
{
    const sd_real acc_ref[3] = {0, 0, -1}, mag_ref[3] = {20, 0, 45};
    int k;
    CHECK_EQ_INT(sd_triad_ref_init(ref, acc_ref, mag_ref, SD_TRIAD_BALANCED), SD_OK);
    for (k = 0; k < n; k++) {
        acc[3 * k] = 0, acc[3 * k + 1] = 0, acc[3 * k + 2] = SD_C(-9.81);
        mag[3 * k] = 20, mag[3 * k + 1] = 0, mag[3 * k + 2] = 45;
    }
}

#endif
