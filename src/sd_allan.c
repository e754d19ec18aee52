/* Streaming overlapping Allan variance; see sd_allan.h for the scheme. */
#include "sd_allan.h"

#include "sd_real.h"

/* (hi, lo) += (bh, bl): double-double sum; exact for integer data. */
static void dd_acc(double *hi, double *lo, double bh, double bl)
{
    double s = *hi + bh;
    double bb = s - *hi;
    double e = (*hi - (s - bb)) + (bh - bb);
    e += *lo + bl;
    *hi = s + e;
    *lo = e - (*hi - s);
}

/* Each channel's rows in a block are padded by one cache line: with a
 * power-of-two block, lagged rows of different blocks and channels would
 * otherwise share L1 sets (and 4K-alias), which halves the kernel's speed. */
#define SD_ALLAN_PAD 8
#define LD(B) ((B) + SD_ALLAN_PAD)

static size_t nfine_of(const sd_allan_config *c)
{
    size_t n = 0;
    while (n < c->ntau && c->m[n] <= c->fine_max)
        n++;
    return n;
}

/* Blocks kept: the fine ring reaches back 2 m + one block of phase, plus the
 * block being written; the base ring also serves the coarse clusters. */
static void sizes(const sd_allan_config *c, size_t nfine, size_t *nslots, size_t *nbase)
{
    size_t q2 = nfine ? 2 * c->m[nfine - 1] / c->block : 0;
    size_t qc = nfine < c->ntau ? 2 * c->m[c->ntau - 1] / c->block : 0;
    *nslots = q2 + 2 + c->batch;
    *nbase = qc + 2 > *nslots ? qc + 2 : *nslots;
}

size_t sd_allan_mem(const sd_allan_config *c)
{
    size_t i, nf, ns, nb, ch;
    if (!c || !c->m || c->channels < 1 || c->ntau < 1 || c->block < 1 || c->batch < 1)
        return 0;
    for (i = 0; i < c->ntau; i++) {
        if (c->m[i] < 1 || (i && c->m[i] <= c->m[i - 1]))
            return 0;
        if (c->m[i] > c->fine_max && c->m[i] % c->block)
            return 0;
        if (c->m[i] > ((size_t)-1) / 4)
            return 0;
    }
    nf = nfine_of(c);
    sizes(c, nf, &ns, &nb);
    ch = c->channels;
    if (ns > ((size_t)-1) / 8 / ch / LD(c->block))
        return 0;
    return ns * ch * LD(c->block) + nb * ch * 2 + c->ntau * ch * 2 + 2 * ch;
}

int sd_allan_init(sd_allan *a, const sd_allan_config *cfg, double *mem, size_t mem_len)
{
    size_t need = sd_allan_mem(cfg), i, ch;
    if (!a || !mem || need == 0 || mem_len < need)
        return SD_ERR_ARG;
    a->cfg = *cfg;
    a->nfine = nfine_of(cfg);
    sizes(cfg, a->nfine, &a->nslots, &a->nbase);
    ch = cfg->channels;
    a->ring = mem;
    a->base = a->ring + a->nslots * ch * LD(cfg->block);
    a->sum = a->base + a->nbase * ch * 2;
    a->offset = a->sum + cfg->ntau * ch * 2;
    a->local = a->offset + ch;
    /* the ring and the base ring are written before they are read (terms
     * need k - 2m >= 0), so only P[0], base[0] and the accumulators start at 0;
     * untouched pages of a large ring are never faulted in */
    for (i = 0; i < ch * 2; i++)
        a->base[i] = 0.0;
    for (i = 0; i < ch; i++)
        a->ring[i * LD(cfg->block)] = 0.0; /* P[0] = 0: row 0 of block 0 */
    for (i = 0; i < cfg->ntau * ch * 2 + 2 * ch; i++)
        a->sum[i] = 0.0;
    a->np = 1; /* P[0] = 0: row 0 of block 0, base 0 */
    a->done = 0;
    return SD_OK;
}

#define SD_ALLAN_LANES 32

/* Runtime dispatch (sd_real.h): fine_range gets an x86-64-v3 clone. The
 * kernels are inlined into fine_range so that the clone compiles them for
 * AVX2 too: called, they would stay baseline code. */
#define SD_ALLAN_CLONES SD_DISPATCH_CLONES
#if defined(__GNUC__)
#define SD_ALLAN_KERNEL static inline __attribute__((always_inline))
#else
#define SD_ALLAN_KERNEL static
#endif

#if defined(__GNUC__) && (defined(__x86_64__) || defined(__aarch64__))
/* Explicit 4-double vectors (GCC/Clang vector extension): one ymm register
 * in the AVX2 clone, two SSE2 registers in the baseline. Left to itself the
 * compiler vectorised the lane loops into shuffles and stack spills, 5x
 * slower than these. */
#define SD_ALLAN_VEC 1
typedef double sd_v4 __attribute__((vector_size(32)));
/* unaligned, and allowed to alias the ring's doubles */
typedef double sd_v4u __attribute__((vector_size(32), aligned(8), may_alias));
#define ld4(p) (*(const sd_v4u *)(p))
#define hsum4(v) (((v)[0] + (v)[1]) + ((v)[2] + (v)[3]))

/* d = (x0 + x2) - 2 x1 + corr, sum of d^2 over n rows */
SD_ALLAN_KERNEL double sumsq(const double *x0, const double *x1, const double *x2, size_t n, double corr)
{
    sd_v4 a0 = {0.0, 0.0, 0.0, 0.0}, a1 = a0, a2 = a0, a3 = a0, d;
    const sd_v4 k = {corr, corr, corr, corr};
    double s = 0.0, e;
    size_t r = 0;
    for (; r + 16 <= n; r += 16) { /* four accumulators hide the FMA latency */
        d = (ld4(x0 + r) + ld4(x2 + r)) - 2.0 * ld4(x1 + r) + k;
        a0 += d * d;
        d = (ld4(x0 + r + 4) + ld4(x2 + r + 4)) - 2.0 * ld4(x1 + r + 4) + k;
        a1 += d * d;
        d = (ld4(x0 + r + 8) + ld4(x2 + r + 8)) - 2.0 * ld4(x1 + r + 8) + k;
        a2 += d * d;
        d = (ld4(x0 + r + 12) + ld4(x2 + r + 12)) - 2.0 * ld4(x1 + r + 12) + k;
        a3 += d * d;
    }
    for (; r + 4 <= n; r += 4) {
        d = (ld4(x0 + r) + ld4(x2 + r)) - 2.0 * ld4(x1 + r) + k;
        a0 += d * d;
    }
    for (; r < n; r++) {
        e = (x0[r] + x2[r]) - 2.0 * x1[r] + corr;
        s += e * e;
    }
    a0 = (a0 + a1) + (a2 + a3);
    return hsum4(a0) + s;
}

#define SD_ALLAN_FUSE 4

/* Four clusters at once: the newest rows x0 are loaded once for all four
 * (2.25 loads per term instead of 3). Adds the sums to out[0..3]. */
SD_ALLAN_KERNEL void sumsq4(const double *x0, const double *const *x1, const double *const *x2, size_t n,
                            const double *corr, double *out)
{
    const double *p10 = x1[0], *p11 = x1[1], *p12 = x1[2], *p13 = x1[3];
    const double *p20 = x2[0], *p21 = x2[1], *p22 = x2[2], *p23 = x2[3];
    const sd_v4 k0 = {corr[0], corr[0], corr[0], corr[0]}, k1 = {corr[1], corr[1], corr[1], corr[1]};
    const sd_v4 k2 = {corr[2], corr[2], corr[2], corr[2]}, k3 = {corr[3], corr[3], corr[3], corr[3]};
    sd_v4 a0 = {0.0, 0.0, 0.0, 0.0}, a1 = a0, a2 = a0, a3 = a0, b0 = a0, b1 = a0, b2 = a0, b3 = a0, v, w, d;
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0, e, u;
    size_t r = 0;
    for (; r + 8 <= n; r += 8) { /* two row vectors per cluster: 8 accumulators */
        v = ld4(x0 + r);
        w = ld4(x0 + r + 4);
        d = (v + ld4(p20 + r)) - 2.0 * ld4(p10 + r) + k0;
        a0 += d * d;
        d = (w + ld4(p20 + r + 4)) - 2.0 * ld4(p10 + r + 4) + k0;
        b0 += d * d;
        d = (v + ld4(p21 + r)) - 2.0 * ld4(p11 + r) + k1;
        a1 += d * d;
        d = (w + ld4(p21 + r + 4)) - 2.0 * ld4(p11 + r + 4) + k1;
        b1 += d * d;
        d = (v + ld4(p22 + r)) - 2.0 * ld4(p12 + r) + k2;
        a2 += d * d;
        d = (w + ld4(p22 + r + 4)) - 2.0 * ld4(p12 + r + 4) + k2;
        b2 += d * d;
        d = (v + ld4(p23 + r)) - 2.0 * ld4(p13 + r) + k3;
        a3 += d * d;
        d = (w + ld4(p23 + r + 4)) - 2.0 * ld4(p13 + r + 4) + k3;
        b3 += d * d;
    }
    for (; r < n; r++) {
        u = x0[r];
        e = (u + p20[r]) - 2.0 * p10[r] + corr[0];
        s0 += e * e;
        e = (u + p21[r]) - 2.0 * p11[r] + corr[1];
        s1 += e * e;
        e = (u + p22[r]) - 2.0 * p12[r] + corr[2];
        s2 += e * e;
        e = (u + p23[r]) - 2.0 * p13[r] + corr[3];
        s3 += e * e;
    }
    a0 += b0;
    out[0] += hsum4(a0) + s0;
    a1 += b1;
    out[1] += hsum4(a1) + s1;
    a2 += b2;
    out[2] += hsum4(a2) + s2;
    a3 += b3;
    out[3] += hsum4(a3) + s3;
}
#else
SD_ALLAN_KERNEL double sumsq(const double *x0, const double *x1, const double *x2, size_t n, double corr)
{
    /* independent lanes: the compiler vectorises them (several vector
     * accumulators hide the add latency) without reassociating anything */
    double acc[SD_ALLAN_LANES], d, s = 0.0;
    size_t r = 0, j;
    for (j = 0; j < SD_ALLAN_LANES; j++)
        acc[j] = 0.0;
    for (; r + SD_ALLAN_LANES <= n; r += SD_ALLAN_LANES)
        for (j = 0; j < SD_ALLAN_LANES; j++) {
            d = (x0[r + j] + x2[r + j]) - 2.0 * x1[r + j] + corr; /* 3 loads, 2 FMAs */
            acc[j] += d * d;
        }
    for (j = 0; r < n; r++, j++) {
        d = (x0[r] + x2[r]) - 2.0 * x1[r] + corr;
        acc[j] += d * d;
    }
    for (j = 0; j < SD_ALLAN_LANES; j++)
        s += acc[j];
    return s;
}

#define SD_ALLAN_FUSE 4

/* Four clusters at once: the newest rows x0 are loaded once for all four
 * (2.25 loads per term instead of 3). Adds the sums to out[0..3]. */
SD_ALLAN_KERNEL void sumsq4(const double *x0, const double *const *x1, const double *const *x2, size_t n,
                   const double *corr, double *out)
{
    double a0[8], a1[8], a2[8], a3[8], d, v;
    const double *p10 = x1[0], *p11 = x1[1], *p12 = x1[2], *p13 = x1[3];
    const double *p20 = x2[0], *p21 = x2[1], *p22 = x2[2], *p23 = x2[3];
    const double c0 = corr[0], c1 = corr[1], c2 = corr[2], c3 = corr[3];
    size_t r = 0, j;
    for (j = 0; j < 8; j++)
        a0[j] = a1[j] = a2[j] = a3[j] = 0.0;
    for (; r + 8 <= n; r += 8)
        for (j = 0; j < 8; j++) {
            v = x0[r + j];
            d = (v + p20[r + j]) - 2.0 * p10[r + j] + c0;
            a0[j] += d * d;
            d = (v + p21[r + j]) - 2.0 * p11[r + j] + c1;
            a1[j] += d * d;
            d = (v + p22[r + j]) - 2.0 * p12[r + j] + c2;
            a2[j] += d * d;
            d = (v + p23[r + j]) - 2.0 * p13[r + j] + c3;
            a3[j] += d * d;
        }
    for (j = 0; r < n; r++, j++) {
        v = x0[r];
        d = (v + p20[r]) - 2.0 * p10[r] + c0;
        a0[j] += d * d;
        d = (v + p21[r]) - 2.0 * p11[r] + c1;
        a1[j] += d * d;
        d = (v + p22[r]) - 2.0 * p12[r] + c2;
        a2[j] += d * d;
        d = (v + p23[r]) - 2.0 * p13[r] + c3;
        a3[j] += d * d;
    }
    for (j = 0; j < 8; j++) {
        out[0] += a0[j];
        out[1] += a1[j];
        out[2] += a2[j];
        out[3] += a3[j];
    }
}

#endif

static size_t clampz(size_t v, size_t lo, size_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* Rows of a block processed for all clusters before moving on: the newest
 * rows stay in L1 and the lagged rows, shared between clusters (the octave
 * grid's lag 2m of cluster m is the lag m of cluster 2m), come from L2
 * instead of each cluster streaming the whole batch from L3 or memory. */
#ifndef SD_ALLAN_TILE
#define SD_ALLAN_TILE 1024
#endif
/* clusters whose per-block constants are kept at once (stack) */
#define SD_ALLAN_GROUP 64

/* Where cluster m reads block b's terms: rows [r0, r1) of the block, the
 * lagged rows change source block at rows s1 and s2. v1 = (row < s1),
 * v2 = (row < s2) pick the lagged row pointers p1[v1], p2[v2] (offset by the
 * row) and the correction corr[v1][v2] (the block-start sums). */
typedef struct {
    size_t r0, s1, s2;
    const double *p1[2], *p2[2];
    double corr[2][2];
} sd_allan_lag;

static void lag_of(const sd_allan *a, uint64_t b, size_t c, size_t m, size_t r1, sd_allan_lag *l)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    const uint64_t k0 = b * (uint64_t)B, m2 = 2 * (uint64_t)m;
    const size_t q1 = m / B, q2 = (2 * m) / B;
    const double *bb = a->base + (size_t)(b % a->nbase) * C * 2 + 2 * c;
    int v1, v2;
    l->r0 = m2 > k0 ? (size_t)(m2 - k0) : 0;
    l->s1 = m % B;
    l->s2 = (2 * m) % B;
    for (v1 = 0; v1 < 2; v1++)
        for (v2 = 0; v2 < 2; v2++) {
            /* only rows [lo, hi) use this pair; the others may lie before
             * the record, where nothing has been written */
            const size_t lo0 = v1 ? 0 : l->s1, lo1 = v2 ? 0 : l->s2;
            const size_t hi0 = v1 ? l->s1 : B, hi1 = v2 ? l->s2 : B;
            size_t lo = l->r0 > lo0 ? l->r0 : lo0, hi = r1 < hi0 ? r1 : hi0;
            const uint64_t j1 = b - q1 - (uint64_t)v1, j2 = b - q2 - (uint64_t)v2;
            const double *b1, *b2;
            double hi_, lo_;
            lo = lo > lo1 ? lo : lo1;
            hi = hi < hi1 ? hi : hi1;
            if (lo >= hi)
                continue;
            l->p1[v1] = a->ring + (size_t)(j1 % a->nslots) * C * LD(B) + c * LD(B) + (v1 ? B : 0) - l->s1;
            l->p2[v2] = a->ring + (size_t)(j2 % a->nslots) * C * LD(B) + c * LD(B) + (v2 ? B : 0) - l->s2;
            b1 = a->base + (size_t)(j1 % a->nbase) * C * 2 + 2 * c;
            b2 = a->base + (size_t)(j2 % a->nbase) * C * 2 + 2 * c;
            hi_ = bb[0];
            lo_ = bb[1];
            dd_acc(&hi_, &lo_, -2.0 * b1[0], -2.0 * b1[1]);
            dd_acc(&hi_, &lo_, b2[0], b2[1]);
            l->corr[v1][v2] = hi_ + lo_;
        }
}

/* Terms d_i of the fine clusters whose newest prefix index lies in blocks
 * [b0, b0 + nb), all rows but r1 rows of the last. Loop order block,
 * channel, tile of SD_ALLAN_TILE rows, group of four clusters. Each tile is
 * cut where any cluster of the group changes source block, so that inside
 * a segment every pointer is contiguous and every correction constant.
 * acc holds (hi, lo) pairs when dd, else plain sums. */
SD_ALLAN_CLONES
static void fine_range(const sd_allan *a, uint64_t b0, size_t nb, size_t r1_last, double *acc, int dd)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    sd_allan_lag lag[SD_ALLAN_GROUP];
    double tot[SD_ALLAN_GROUP];
    size_t ib, c, g0, ng, q, ta, t0, k;
    for (ib = 0; ib < nb; ib++) {
        const uint64_t b = b0 + ib, k0 = b * (uint64_t)B;
        const size_t r1 = ib + 1 == nb ? r1_last : B;
        for (c = 0; c < C; c++) {
            const double *cur = a->ring + (size_t)(b % a->nslots) * C * LD(B) + c * LD(B);
            for (g0 = 0; g0 < a->nfine; g0 += SD_ALLAN_GROUP) {
                /* the clusters of this group with a term in this block */
                ng = a->nfine - g0 < SD_ALLAN_GROUP ? a->nfine - g0 : SD_ALLAN_GROUP;
                while (ng > 0 && k0 + r1 <= 2 * (uint64_t)a->cfg.m[g0 + ng - 1])
                    ng--; /* newest index k0 + r1 - 1 < 2m: none yet */
                if (ng == 0)
                    break;
                for (q = 0; q < ng; q++) {
                    lag_of(a, b, c, a->cfg.m[g0 + q], r1, &lag[q]);
                    tot[q] = 0.0;
                }
                for (ta = 0; ta < r1; ta += SD_ALLAN_TILE) {
                    const size_t tb = r1 - ta < SD_ALLAN_TILE ? r1 : ta + SD_ALLAN_TILE;
                    for (t0 = 0; t0 < ng; t0 += SD_ALLAN_FUSE) {
                        const size_t nt = ng - t0 < SD_ALLAN_FUSE ? ng - t0 : SD_ALLAN_FUSE;
                        size_t cut[3 * SD_ALLAN_FUSE + 2], ncut = 0, seg;
                        cut[ncut++] = ta;
                        cut[ncut++] = tb;
                        for (q = 0; q < nt; q++) {
                            const sd_allan_lag *l = &lag[t0 + q];
                            cut[ncut++] = clampz(l->r0, ta, tb);
                            cut[ncut++] = clampz(l->s1, ta, tb);
                            cut[ncut++] = clampz(l->s2, ta, tb);
                        }
                        for (k = 1; k < ncut; k++) { /* insertion sort, at most 14 points */
                            size_t v = cut[k], j = k;
                            while (j > 0 && cut[j - 1] > v) {
                                cut[j] = cut[j - 1];
                                j--;
                            }
                            cut[j] = v;
                        }
                        for (seg = 0; seg + 1 < ncut; seg++) {
                            const size_t ra = cut[seg], rb = cut[seg + 1];
                            const double *p1[SD_ALLAN_FUSE], *p2[SD_ALLAN_FUSE];
                            double corr[SD_ALLAN_FUSE];
                            size_t idx[SD_ALLAN_FUSE], na = 0;
                            if (ra >= rb)
                                continue;
                            for (q = 0; q < nt; q++) {
                                const sd_allan_lag *l = &lag[t0 + q];
                                const int v1 = ra < l->s1, v2 = ra < l->s2;
                                if (ra < l->r0)
                                    continue;
                                p1[na] = l->p1[v1] + ra;
                                p2[na] = l->p2[v2] + ra;
                                corr[na] = l->corr[v1][v2];
                                idx[na++] = t0 + q;
                            }
                            if (na == SD_ALLAN_FUSE) {
                                double out[SD_ALLAN_FUSE] = {0.0, 0.0, 0.0, 0.0};
                                sumsq4(cur + ra, p1, p2, rb - ra, corr, out);
                                for (k = 0; k < SD_ALLAN_FUSE; k++)
                                    tot[idx[k]] += out[k];
                            } else {
                                for (k = 0; k < na; k++)
                                    tot[idx[k]] += sumsq(cur + ra, p1[k], p2[k], rb - ra, corr[k]);
                            }
                        }
                    }
                }
                for (q = 0; q < ng; q++) {
                    const size_t t = g0 + q;
                    if (dd)
                        dd_acc(&acc[2 * (t * C + c)], &acc[2 * (t * C + c) + 1], tot[q], 0.0);
                    else
                        acc[t * C + c] += tot[q];
                }
            }
        }
    }
}

/* Coarse clusters: one term per block start, from the block-start sums. */
static void coarse_block(sd_allan *a, uint64_t b)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    const double *bb = a->base + (size_t)(b % a->nbase) * C * 2;
    size_t t, c;
    for (t = a->nfine; t < a->cfg.ntau; t++) {
        const uint64_t mb = a->cfg.m[t] / B;
        const double *b1, *b2;
        if (b < 2 * mb)
            continue;
        b1 = a->base + (size_t)((b - mb) % a->nbase) * C * 2;
        b2 = a->base + (size_t)((b - 2 * mb) % a->nbase) * C * 2;
        for (c = 0; c < C; c++) {
            double hi = bb[2 * c], lo = bb[2 * c + 1], d;
            dd_acc(&hi, &lo, -2.0 * b1[2 * c], -2.0 * b1[2 * c + 1]);
            dd_acc(&hi, &lo, b2[2 * c], b2[2 * c + 1]);
            d = hi + lo;
            dd_acc(&a->sum[2 * (t * C + c)], &a->sum[2 * (t * C + c) + 1], d * d, 0.0);
        }
    }
}

/* Running sums of n rows into channel-major rows dst[c * ld + i]: l[c] +=
 * x[i * stride + c] - off[c]. The channels are independent dependency
 * chains, four to a vector where the build has them. */
SD_ALLAN_CLONES
static void prefix_rows(const double *x, size_t n, size_t stride, size_t C, double *l, const double *off,
                        double *dst, size_t ld)
{
    size_t c0 = 0, i, g;
#ifdef SD_ALLAN_VEC
    for (; c0 + 8 <= C; c0 += 8) { /* two vectors: two chains in flight */
        sd_v4 u = ld4(l + c0), w = ld4(l + c0 + 4);
        const sd_v4 ou = ld4(off + c0), ow = ld4(off + c0 + 4);
        double *d = dst + c0 * ld;
        for (i = 0; i < n; i++) {
            const double *src = x + i * stride + c0;
            u += ld4(src) - ou;
            w += ld4(src + 4) - ow;
            for (g = 0; g < 4; g++) {
                d[g * ld + i] = u[g];
                d[(g + 4) * ld + i] = w[g];
            }
        }
        for (g = 0; g < 4; g++) {
            l[c0 + g] = u[g];
            l[c0 + 4 + g] = w[g];
        }
    }
    for (; c0 + 4 <= C; c0 += 4) {
        sd_v4 u = ld4(l + c0);
        const sd_v4 ou = ld4(off + c0);
        double *d = dst + c0 * ld;
        for (i = 0; i < n; i++) {
            u += ld4(x + i * stride + c0) - ou;
            for (g = 0; g < 4; g++)
                d[g * ld + i] = u[g];
        }
        for (g = 0; g < 4; g++)
            l[c0 + g] = u[g];
    }
#endif
    for (; c0 < C; c0 += 4) {
        const size_t nc = C - c0 < 4 ? C - c0 : 4;
        double v[4], o[4];
        for (g = 0; g < nc; g++) {
            v[g] = l[c0 + g];
            o[g] = off[c0 + g];
        }
        for (i = 0; i < n; i++)
            for (g = 0; g < nc; g++) {
                v[g] += x[i * stride + c0 + g] - o[g];
                dst[(c0 + g) * ld + i] = v[g];
            }
        for (g = 0; g < nc; g++)
            l[c0 + g] = v[g];
    }
}

/* x - x is 0 for finite x and NaN otherwise; lanes keep the loop fast */
SD_ALLAN_CLONES
static int all_finite(const double *x, size_t nrows, size_t C, size_t stride)
{
    double z[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    size_t r, c, j;
    if (stride == C) {
        const size_t n = nrows * C;
        r = 0;
#ifdef SD_ALLAN_VEC
        {
            sd_v4 z0 = {0.0, 0.0, 0.0, 0.0}, z1 = z0;
            for (; r + 8 <= n; r += 8) {
                z0 += ld4(x + r) - ld4(x + r);
                z1 += ld4(x + r + 4) - ld4(x + r + 4);
            }
            z0 += z1;
            z[0] = hsum4(z0);
        }
#endif
        for (; r + 8 <= n; r += 8)
            for (j = 0; j < 8; j++)
                z[j] += x[r + j] - x[r + j];
        for (; r < n; r++)
            z[0] += x[r] - x[r];
    } else {
        for (r = 0; r < nrows; r++)
            for (c = 0; c < C; c++)
                z[0] += x[r * stride + c] - x[r * stride + c];
    }
    for (j = 1; j < 8; j++)
        z[0] += z[j];
    return z[0] == 0.0;
}

int sd_allan_push(sd_allan *a, const double *x, size_t nrows, size_t stride)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    size_t r, c;
    if (!all_finite(x, nrows, C, stride))
        return SD_ERR_NAN;
    if (a->np == 1 && nrows > 0)
        for (c = 0; c < C; c++)
            a->offset[c] = x[c];
    r = 0;
    while (r < nrows) {
        const uint64_t k = a->np, b = k / B; /* new prefix index P[k] */
        const size_t rr = (size_t)(k % B);
        double *slot = a->ring + (size_t)(b % a->nslots) * C * LD(B);
        if (rr == 0) {
            /* P[k] starts block b: its base closes block b-1 */
            const double *row = x + r * stride;
            double *bnew = a->base + (size_t)(b % a->nbase) * C * 2;
            const double *bold = a->base + (size_t)((b - 1) % a->nbase) * C * 2;
            for (c = 0; c < C; c++) {
                double hi = bold[2 * c], lo = bold[2 * c + 1];
                dd_acc(&hi, &lo, a->local[c] + (row[c] - a->offset[c]), 0.0);
                bnew[2 * c] = hi;
                bnew[2 * c + 1] = lo;
                a->local[c] = 0.0;
                slot[c * LD(B)] = 0.0;
            }
            a->np = k + 1;
            r++;
            if (b - a->done >= a->cfg.batch) {
                fine_range(a, a->done, (size_t)(b - a->done), B, a->sum, 1);
                a->done = b;
            }
            coarse_block(a, b);
        } else {
            /* rows that stay inside block b */
            const size_t n = B - rr < nrows - r ? B - rr : nrows - r;
            prefix_rows(x + r * stride, n, stride, C, a->local, a->offset, slot + rr, LD(B));
            a->np = k + n;
            r += n;
        }
    }
    return SD_OK;
}

uint64_t sd_allan_samples(const sd_allan *a)
{
    return a->np - 1;
}

uint64_t sd_allan_count(const sd_allan *a, size_t t)
{
    const uint64_t m2 = 2 * (uint64_t)a->cfg.m[t], B = a->cfg.block;
    uint64_t bmax;
    if (t < a->nfine)
        return a->np > m2 ? a->np - m2 : 0;
    bmax = (a->np - 1) / B;
    return bmax >= m2 / B ? bmax - m2 / B + 1 : 0;
}

void sd_allan_result(const sd_allan *a, double *sumsq_out, double *avar)
{
    const size_t C = a->cfg.channels, B = a->cfg.block, T = a->cfg.ntau;
    const uint64_t b = (a->np - 1) / B; /* block being written */
    const size_t r1 = (size_t)((a->np - 1) % B) + 1;
    double *out = sumsq_out ? sumsq_out : avar;
    size_t t, c;
    if (!out)
        return;
    for (t = 0; t < T * C; t++)
        out[t] = a->sum[2 * t] + a->sum[2 * t + 1];
    /* the block being written has r1 rows not yet folded into the sums */
    fine_range(a, a->done, (size_t)(b - a->done) + 1, r1, out, 0);
    if (!avar)
        return;
    for (t = 0; t < T; t++) {
        const double m = (double)a->cfg.m[t];
        const uint64_t n = sd_allan_count(a, t);
        for (c = 0; c < C; c++)
            avar[t * C + c] = n ? out[t * C + c] / (2.0 * m * m * (double)n) : (double)NAN;
    }
}
