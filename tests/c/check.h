/* Minimal assertions for the C unit tests: count failures, print where,
 * keep going (one run shows every broken case); main returns check_done(). */
#ifndef CHECK_H
#define CHECK_H

#include <math.h>
#include <stdio.h>

#include "sd_real.h"

static int check_failures = 0;
static int check_count = 0;

/* Tolerance scaled to the build: tol64 in double, tol32 in float. */
#define TOL(tol64, tol32) (sizeof(sd_real) == sizeof(double) ? (tol64) : (tol32))

#define CHECK(cond)                                                                                \
    do {                                                                                           \
        check_count++;                                                                             \
        if (!(cond)) {                                                                             \
            check_failures++;                                                                      \
            fprintf(stderr, "%s:%d: CHECK failed: %s\n", __FILE__, __LINE__, #cond);               \
        }                                                                                          \
    } while (0)

/* |a - b| <= tol, NaN fails */
#define CHECK_NEAR(a, b, tol)                                                                      \
    do {                                                                                           \
        double check_a_ = (double)(a), check_b_ = (double)(b), check_t_ = (double)(tol);           \
        check_count++;                                                                             \
        if (!(fabs(check_a_ - check_b_) <= check_t_)) {                                            \
            check_failures++;                                                                      \
            fprintf(stderr, "%s:%d: %s = %.17g, %s = %.17g, |diff| %.3g > %.3g\n", __FILE__,       \
                    __LINE__, #a, check_a_, #b, check_b_, fabs(check_a_ - check_b_), check_t_);    \
        }                                                                                          \
    } while (0)

#define CHECK_EQ_INT(a, b)                                                                         \
    do {                                                                                           \
        long check_a_ = (long)(a), check_b_ = (long)(b);                                           \
        check_count++;                                                                             \
        if (check_a_ != check_b_) {                                                                \
            check_failures++;                                                                      \
            fprintf(stderr, "%s:%d: %s = %ld, expected %s = %ld\n", __FILE__, __LINE__, #a,        \
                    check_a_, #b, check_b_);                                                       \
        }                                                                                          \
    } while (0)

static inline int check_done(const char *name)
{
    printf("%s (%s): %d checks, %d failed\n", name,
           sizeof(sd_real) == sizeof(double) ? "double" : "float", check_count, check_failures);
    return check_failures != 0;
}

/* Deterministic uniform [0,1) (xorshift64*): no libc rand state, same on every host. */
static unsigned long long check_rng_state = 0x9E3779B97F4A7C15ULL;
static inline double check_uniform(void)
{
    unsigned long long x = check_rng_state;
    x ^= x >> 12;
    x ^= x << 25;
    x ^= x >> 27;
    check_rng_state = x;
    return (double)((x * 0x2545F4914F6CDD1DULL) >> 11) * (1.0 / 9007199254740992.0);
}
/* standard normal (Box-Muller) */
static inline double check_normal(void)
{
    double u = check_uniform(), v = check_uniform();
    if (u < 1e-300)
        u = 1e-300;
    return sqrt(-2.0 * log(u)) * cos(6.283185307179586 * v);
}

/* Angle (rad) between the attitudes of two quaternions, sign-blind and
 * accurate near zero: for unit quaternions |a - b| = 2 sin(angle / 4). */
static inline double check_quat_angle(const sd_real a[4], const sd_real b[4])
{
    double na = 0.0, nb = 0.0, dot = 0.0, s2 = 0.0, sgn;
    int i;
    for (i = 0; i < 4; i++) {
        na += (double)a[i] * a[i];
        nb += (double)b[i] * b[i];
        dot += (double)a[i] * b[i];
    }
    na = sqrt(na);
    nb = sqrt(nb);
    sgn = dot < 0.0 ? -1.0 : 1.0;
    for (i = 0; i < 4; i++) {
        double e = (double)a[i] / na - sgn * (double)b[i] / nb;
        s2 += e * e;
    }
    return 4.0 * asin(fmin(1.0, sqrt(s2) / 2.0));
}

static inline int check_quat_finite(const sd_real q[4])
{
    int i;
    for (i = 0; i < 4; i++)
        if (!isfinite((double)q[i]))
            return 0;
    return 1;
}

#endif
