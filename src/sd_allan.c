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
    if (ns > ((size_t)-1) / 8 / ch / c->block)
        return 0;
    return ns * ch * c->block + nb * ch * 2 + c->ntau * ch * 2 + 2 * ch;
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
    a->base = a->ring + a->nslots * ch * cfg->block;
    a->sum = a->base + a->nbase * ch * 2;
    a->offset = a->sum + cfg->ntau * ch * 2;
    a->local = a->offset + ch;
    for (i = 0; i < need; i++)
        mem[i] = 0.0;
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

/* Terms d_i of the fine clusters whose newest prefix index lies in blocks
 * [b0, b0 + nb), all rows but r1 rows of the last. Loop order channel, tau,
 * block: the history windows of neighbouring clusters overlap, so they are
 * read from cache rather than memory. acc holds (hi, lo) pairs when dd. */
static void fine_range(const sd_allan *a, uint64_t b0, size_t nb, size_t r1_last, double *acc, int dd)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    size_t t, c, ib;
    for (c = 0; c < C; c++)
        for (t = 0; t < a->nfine; t++) {
            const size_t m = a->cfg.m[t];
            const uint64_t m2 = 2 * (uint64_t)m;
            const size_t q1 = m / B, s1 = m % B, q2 = (2 * m) / B, s2 = (2 * m) % B;
            double tot = 0.0;
            for (ib = 0; ib < nb; ib++) {
                const uint64_t b = b0 + ib, k0 = b * (uint64_t)B;
                const size_t r1 = ib + 1 == nb ? r1_last : B;
                const double *cur = a->ring + (size_t)(b % a->nslots) * C * B + c * B;
                const double *bb = a->base + (size_t)(b % a->nbase) * C * 2 + 2 * c;
                size_t r0, seg, cut[4];
                if (k0 + r1 <= m2)
                    continue; /* newest index k0 + r1 - 1 < 2m: no term yet */
                r0 = m2 > k0 ? (size_t)(m2 - k0) : 0;
                cut[0] = r0;
                cut[1] = clampz(s1 < s2 ? s1 : s2, r0, r1);
                cut[2] = clampz(s1 < s2 ? s2 : s1, r0, r1);
                cut[3] = r1;
                for (seg = 0; seg < 3; seg++) {
                    const size_t ra = cut[seg], rb = cut[seg + 1];
                    uint64_t j1, j2;
                    size_t o1, o2;
                    const double *b1, *b2;
                    double hi, lo;
                    if (ra >= rb)
                        continue;
                    /* the segment lies wholly on one side of s1 and of s2 */
                    j1 = b - q1 - (ra < s1 ? 1 : 0);
                    o1 = ra + (ra < s1 ? B : 0) - s1;
                    j2 = b - q2 - (ra < s2 ? 1 : 0);
                    o2 = ra + (ra < s2 ? B : 0) - s2;
                    b1 = a->base + (size_t)(j1 % a->nbase) * C * 2 + 2 * c;
                    b2 = a->base + (size_t)(j2 % a->nbase) * C * 2 + 2 * c;
                    hi = bb[0];
                    lo = bb[1];
                    dd_acc(&hi, &lo, -2.0 * b1[0], -2.0 * b1[1]);
                    dd_acc(&hi, &lo, b2[0], b2[1]);
                    tot += sumsq(cur + ra, a->ring + (size_t)(j1 % a->nslots) * C * B + c * B + o1,
                                 a->ring + (size_t)(j2 % a->nslots) * C * B + c * B + o2, rb - ra,
                                 hi + lo);
                }
            }
            if (dd)
                dd_acc(&acc[2 * (t * C + c)], &acc[2 * (t * C + c) + 1], tot, 0.0);
            else
                acc[t * C + c] += tot;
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
        double *slot = a->ring + (size_t)(b % a->nslots) * C * B;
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
                slot[c * B] = 0.0;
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
                    double *dst = slot + c0 * B + rr + i;
                    for (g = 0; g < nc; g++) {
                        l[g] += src[g] - off[g];
                        dst[g * B] = l[g];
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
