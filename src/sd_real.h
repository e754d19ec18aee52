/* Scalar type of the whole core: float by default (the Uno has no double),
 * double when compiled with -DSD_DOUBLE. One source, two builds. */
#ifndef SD_REAL_H
#define SD_REAL_H

#include <math.h>

#ifdef SD_DOUBLE
typedef double sd_real;
#define SD_SQRT sqrt
#define SD_SIN sin
#define SD_COS cos
#define SD_ATAN2 atan2
#define SD_ASIN asin
#define SD_ACOS acos
#define SD_FABS fabs
#define SD_EPS 1e-12
#define SD_C(x) (x)
#else
typedef float sd_real;
#define SD_SQRT sqrtf
#define SD_SIN sinf
#define SD_COS cosf
#define SD_ATAN2 atan2f
#define SD_ASIN asinf
#define SD_ACOS acosf
#define SD_FABS fabsf
#define SD_EPS 1e-6f
#define SD_C(x) (x##f)
#endif

#define SD_PI SD_C(3.14159265358979323846)

/* restrict is C99; C++ (the binding includes these headers) spells it __restrict */
#if defined(__cplusplus)
#define SD_RESTRICT __restrict
#else
#define SD_RESTRICT restrict
#endif

/* Forces inlining of small hot kernels on hosts (so loops with a constant
 * size unroll); on the AVR plain static keeps one copy and saves flash. */
#if defined(__GNUC__) && !defined(__AVR__)
#define SD_HOT_INLINE static inline __attribute__((always_inline))
#else
#define SD_HOT_INLINE static
#endif

/* A small helper: out of line on the AVR (one copy in the short flash, its
 * operands in registers around the float calls), inlined on hosts (speed). */
#if defined(__GNUC__) && defined(__AVR__)
#define SD_HELPER static __attribute__((noinline))
#else
#define SD_HELPER SD_HOT_INLINE
#endif

/* Runtime CPU dispatch for the host's long loops (the Allan kernels): the
 * build stays portable (baseline x86-64) while a CPU with AVX2 + FMA runs a
 * clone compiled for x86-64-v3, picked by CPU features ("arch=haswell" would
 * be picked by CPU model, so never on AMD). GCC >= 12 on x86-64 Linux only
 * (ifunc); a no-op elsewhere, the AVR included. Enabled by the host build
 * (-DSD_DISPATCH). */
#if defined(SD_DISPATCH) && defined(__GNUC__) && !defined(__clang__) && defined(__x86_64__) &&     \
    defined(__linux__) && __GNUC__ >= 12
#define SD_DISPATCH_CLONES __attribute__((target_clones("arch=x86-64-v3", "default")))
#else
#define SD_DISPATCH_CLONES
#endif

/* Constant tables: in flash on the AVR (read with memcpy_P; a const table
 * would otherwise be copied into its 2 KB of RAM at start-up) */
#if defined(__AVR__)
#include <avr/pgmspace.h>
#define SD_FLASH PROGMEM
#define SD_FLASH_COPY memcpy_P
#else
#include <string.h>
#define SD_FLASH
#define SD_FLASH_COPY memcpy
#endif

/* C99 isfinite: an exponent-bit test, far cheaper on the Uno than float
 * arithmetic (avr-libc and glibc both provide it) */
#define SD_FINITE(x) isfinite(x)

#endif
