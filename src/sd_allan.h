/* Streaming overlapping Allan variance (the paper's eq. 12, section 2.4) of
 * many channels at once, in memory bounded by the largest cluster.
 *
 * For a cluster of m samples the engine accumulates, per channel,
 *     S(m) = sum_i d_i^2,  d_i = P[i+2m] - 2 P[i+m] + P[i],
 * P the prefix sums of the samples (P[0] = 0); AVAR = S / (2 m^2 count).
 * With N samples the full overlap has count = N - 2m + 1 terms (the same
 * estimator as allantools.oadev on rate data).
 *
 * Numerics: P is kept as a double-double "base" at every block start plus a
 * short local sum inside the block (|local| <= block * |x|), after removing
 * the first sample of each channel. The rounding error of every d_i is then
 * independent of the record length (sound to 1e9+ samples); integer input
 * (raw i16 counts) is summed exactly.
 *
 * Clusters m <= fine_max use every i (full overlap, history of 2 fine_max
 * samples). Longer clusters, which must be multiples of the block, use the
 * block starts only (stride = block): memory grows with the longest cluster
 * divided by the block, so hours-long clusters fit in a few MB.
 *
 * No heap: the caller provides sd_allan_mem() doubles. Accumulation is in
 * `double` (32-bit on AVR, where this is only a curiosity). */
#ifndef SD_ALLAN_H
#define SD_ALLAN_H

#include <stddef.h>
#include <stdint.h>

#include "sd_status.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    size_t channels; /* >= 1 */
    size_t ntau;     /* >= 1 */
    const size_t *m; /* ntau cluster sizes, strictly ascending, >= 1 (caller memory, kept) */
    size_t block;    /* rows per block, >= 1 (Python uses 8192) */
    size_t fine_max; /* clusters <= fine_max use the full overlap */
    size_t batch;    /* blocks folded in at once, >= 1 (Python uses 32: cache reuse) */
} sd_allan_config;

typedef struct {
    sd_allan_config cfg;
    size_t nfine;   /* taus [0, nfine) are fine, the rest use block stride */
    size_t nslots;  /* blocks of local prefix sums kept */
    size_t nbase;   /* block-start prefix sums kept */
    double *ring;   /* nslots * channels * (block + 8), channel-major inside a block */
    double *base;   /* nbase * channels * 2 (hi, lo) */
    double *sum;    /* ntau * channels * 2: sum of d^2 as (hi, lo) */
    double *offset; /* channels: first sample */
    double *local;  /* channels: sum since the current block start */
    uint64_t np;    /* prefix values known = samples pushed + 1 */
    uint64_t done;  /* blocks before this one are folded into sum */
} sd_allan;

/* Doubles of caller memory needed for cfg, 0 when cfg is invalid. */
size_t sd_allan_mem(const sd_allan_config *cfg);

/* SD_OK or SD_ERR_ARG (invalid cfg or mem_len < sd_allan_mem(cfg)). mem need not be
 * zeroed: the engine never reads what it has not written. */
int sd_allan_init(sd_allan *a, const sd_allan_config *cfg, double *mem, size_t mem_len);

/* nrows samples, row r channel c at x[r * stride + c]. A non-finite value
 * anywhere returns SD_ERR_NAN and leaves the state untouched. */
int sd_allan_push(sd_allan *a, const double *x, size_t nrows, size_t stride);

/* Samples pushed so far. */
uint64_t sd_allan_samples(const sd_allan *a);

/* Number of d_i terms of tau t so far (0 when the record is too short). */
uint64_t sd_allan_count(const sd_allan *a, size_t t);

/* Result so far, without changing the state: sumsq[t * channels + c] = S,
 * avar[...] = S / (2 m^2 count) or NaN when count is 0. Either may be NULL. */
void sd_allan_result(const sd_allan *a, double *sumsq, double *avar);

#ifdef __cplusplus
}
#endif
#endif
