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

static double sumsq(const double *x0, const double *x1, const double *x2, size_t n, double corr)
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

static size_t clampz(size_t v, size_t lo, size_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

#define SD_ALLAN_FUSE 4

/* Four clusters at once: the newest rows x0 are loaded once for all four
 * (2.25 loads per term instead of 3). Adds the sums to out[0..3]. */
static void sumsq4(const double *x0, const double *const *x1, const double *const *x2, size_t n,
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

/* Terms d_i of the fine clusters whose newest prefix index lies in blocks
 * [b0, b0 + nb), all rows but r1 rows of the last. Loop order channel,
 * group of clusters, block: the history windows of neighbouring clusters
 * overlap, so they are read from cache rather than memory. Each block is
 * cut where any cluster of the group changes source block, so that inside
 * a segment every pointer is contiguous and every correction constant.
 * acc holds (hi, lo) pairs when dd, else plain sums. */
SD_DISPATCH_CLONES
static void fine_range(const sd_allan *a, uint64_t b0, size_t nb, size_t r1_last, double *acc, int dd)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    size_t t0, c, ib, q;
    for (c = 0; c < C; c++)
        for (t0 = 0; t0 < a->nfine; t0 += SD_ALLAN_FUSE) {
            const size_t nt = a->nfine - t0 < SD_ALLAN_FUSE ? a->nfine - t0 : SD_ALLAN_FUSE;
            double tot[SD_ALLAN_FUSE] = {0.0, 0.0, 0.0, 0.0};
            for (ib = 0; ib < nb; ib++) {
                const uint64_t b = b0 + ib, k0 = b * (uint64_t)B;
                const size_t r1 = ib + 1 == nb ? r1_last : B;
                const double *cur = a->ring + (size_t)(b % a->nslots) * C * LD(B) + c * LD(B);
                const double *bb = a->base + (size_t)(b % a->nbase) * C * 2 + 2 * c;
                size_t r0[SD_ALLAN_FUSE], cut[3 * SD_ALLAN_FUSE + 1], ncut = 0, k, seg;
                int act[SD_ALLAN_FUSE], any = 0;
                for (q = 0; q < nt; q++) {
                    const size_t m = a->cfg.m[t0 + q];
                    const uint64_t m2 = 2 * (uint64_t)m;
                    act[q] = k0 + r1 > m2; /* newest index k0 + r1 - 1 >= 2m */
                    if (!act[q])
                        continue;
                    any = 1;
                    r0[q] = m2 > k0 ? (size_t)(m2 - k0) : 0;
                    cut[ncut++] = r0[q];
                    cut[ncut++] = clampz(m % B, r0[q], r1);
                    cut[ncut++] = clampz((2 * m) % B, r0[q], r1);
                }
                if (!any)
                    continue;
                cut[ncut++] = r1;
                for (k = 1; k < ncut; k++) { /* insertion sort, at most 13 points */
                    size_t v = cut[k], l = k;
                    while (l > 0 && cut[l - 1] > v) {
                        cut[l] = cut[l - 1];
                        l--;
                    }
                    cut[l] = v;
                }
                for (seg = 0; seg + 1 < ncut; seg++) {
                    const size_t ra = cut[seg], rb = cut[seg + 1];
                    const double *p1[SD_ALLAN_FUSE], *p2[SD_ALLAN_FUSE];
                    double corr[SD_ALLAN_FUSE];
                    size_t idx[SD_ALLAN_FUSE], na = 0;
                    if (ra >= rb)
                        continue;
                    for (q = 0; q < nt; q++) {
                        const size_t m = a->cfg.m[t0 + q];
                        const size_t q1 = m / B, s1 = m % B, q2 = (2 * m) / B, s2 = (2 * m) % B;
                        uint64_t j1, j2;
                        const double *b1, *b2;
                        double hi, lo;
                        if (!act[q] || ra < r0[q])
                            continue;
                        /* the segment lies wholly on one side of s1 and of s2 */
                        j1 = b - q1 - (ra < s1 ? 1 : 0);
                        j2 = b - q2 - (ra < s2 ? 1 : 0);
                        p1[na] = a->ring + (size_t)(j1 % a->nslots) * C * LD(B) + c * LD(B) + ra +
                                 (ra < s1 ? B : 0) - s1;
                        p2[na] = a->ring + (size_t)(j2 % a->nslots) * C * LD(B) + c * LD(B) + ra +
                                 (ra < s2 ? B : 0) - s2;
                        b1 = a->base + (size_t)(j1 % a->nbase) * C * 2 + 2 * c;
                        b2 = a->base + (size_t)(j2 % a->nbase) * C * 2 + 2 * c;
                        hi = bb[0];
                        lo = bb[1];
                        dd_acc(&hi, &lo, -2.0 * b1[0], -2.0 * b1[1]);
                        dd_acc(&hi, &lo, b2[0], b2[1]);
                        corr[na] = hi + lo;
                        idx[na++] = q;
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
            for (q = 0; q < nt; q++) {
                const size_t t = t0 + q;
                if (dd)
                    dd_acc(&acc[2 * (t * C + c)], &acc[2 * (t * C + c) + 1], tot[q], 0.0);
                else
                    acc[t * C + c] += tot[q];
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

/* x - x is 0 for finite x and NaN otherwise; lanes keep the loop fast */
static int all_finite(const double *x, size_t nrows, size_t C, size_t stride)
{
    double z[8] = {0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0};
    size_t r, c, j;
    if (stride == C) {
        const size_t n = nrows * C;
        for (r = 0; r + 8 <= n; r += 8)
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
            /* rows that stay inside block b; channels interleaved so that the
             * C running sums are independent dependency chains */
            size_t n = B - rr < nrows - r ? B - rr : nrows - r, i, c0, g, nc;
            for (c0 = 0; c0 < C; c0 += 8) {
                double l[8], off[8];
                nc = C - c0 < 8 ? C - c0 : 8;
                for (g = 0; g < nc; g++) {
                    l[g] = a->local[c0 + g];
                    off[g] = a->offset[c0 + g];
                }
                for (i = 0; i < n; i++) {
                    const double *src = x + (r + i) * stride + c0;
                    double *dst = slot + c0 * LD(B) + rr + i;
                    for (g = 0; g < nc; g++) {
                        l[g] += src[g] - off[g];
                        dst[g * LD(B)] = l[g];
                    }
                }
                for (g = 0; g < nc; g++)
                    a->local[c0 + g] = l[g];
            }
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
