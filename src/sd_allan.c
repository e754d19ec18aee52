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
    *nslots = q2 + 3;
    *nbase = qc + 2 > q2 + 3 ? qc + 2 : q2 + 3;
}

size_t sd_allan_mem(const sd_allan_config *c)
{
    size_t i, nf, ns, nb, ch;
    if (!c || !c->m || c->channels < 1 || c->ntau < 1 || c->block < 1)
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
    return SD_OK;
}

static double sumsq(const double *x0, const double *x1, const double *x2, size_t n, double corr)
{
    /* four independent sums: the loop pipelines without reassociation flags */
    double s0 = 0.0, s1 = 0.0, s2 = 0.0, s3 = 0.0, d0, d1, d2, d3;
    size_t r = 0;
    for (; r + 4 <= n; r += 4) {
        d0 = ((x0[r] - x1[r]) - (x1[r] - x2[r])) + corr;
        d1 = ((x0[r + 1] - x1[r + 1]) - (x1[r + 1] - x2[r + 1])) + corr;
        d2 = ((x0[r + 2] - x1[r + 2]) - (x1[r + 2] - x2[r + 2])) + corr;
        d3 = ((x0[r + 3] - x1[r + 3]) - (x1[r + 3] - x2[r + 3])) + corr;
        s0 += d0 * d0;
        s1 += d1 * d1;
        s2 += d2 * d2;
        s3 += d3 * d3;
    }
    for (; r < n; r++) {
        d0 = ((x0[r] - x1[r]) - (x1[r] - x2[r])) + corr;
        s0 += d0 * d0;
    }
    return (s0 + s1) + (s2 + s3);
}

static size_t clampz(size_t v, size_t lo, size_t hi)
{
    return v < lo ? lo : (v > hi ? hi : v);
}

/* Terms d_i whose newest prefix index is in rows [0, r1) of block b, for the
 * fine clusters. acc is (hi, lo) pairs when dd, else plain sums. */
static void fine_block(const sd_allan *a, uint64_t b, size_t r1, double *acc, int dd)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    const uint64_t k0 = b * (uint64_t)B;
    const double *cur = a->ring + (size_t)(b % a->nslots) * C * B;
    const double *bb = a->base + (size_t)(b % a->nbase) * C * 2;
    size_t t;
    for (t = 0; t < a->nfine; t++) {
        const size_t m = a->cfg.m[t];
        const uint64_t m2 = 2 * (uint64_t)m;
        size_t q1 = m / B, s1 = m % B, q2 = (2 * m) / B, s2 = (2 * m) % B, r0, seg;
        size_t cut[4];
        if (k0 + r1 <= m2)
            continue; /* newest index k0 + r1 - 1 < 2m: no term yet */
        r0 = m2 > k0 ? (size_t)(m2 - k0) : 0;
        cut[0] = r0;
        cut[1] = clampz(s1 < s2 ? s1 : s2, r0, r1);
        cut[2] = clampz(s1 < s2 ? s2 : s1, r0, r1);
        cut[3] = r1;
        for (seg = 0; seg < 3; seg++) {
            size_t ra = cut[seg], rb = cut[seg + 1], c;
            uint64_t j1, j2;
            size_t o1, o2;
            const double *p1, *p2, *b1, *b2;
            if (ra >= rb)
                continue;
            /* the segment lies wholly on one side of s1 and of s2 */
            j1 = b - q1 - (ra < s1 ? 1 : 0);
            o1 = ra + (ra < s1 ? B : 0) - s1;
            j2 = b - q2 - (ra < s2 ? 1 : 0);
            o2 = ra + (ra < s2 ? B : 0) - s2;
            p1 = a->ring + (size_t)(j1 % a->nslots) * C * B;
            p2 = a->ring + (size_t)(j2 % a->nslots) * C * B;
            b1 = a->base + (size_t)(j1 % a->nbase) * C * 2;
            b2 = a->base + (size_t)(j2 % a->nbase) * C * 2;
            for (c = 0; c < C; c++) {
                double hi = bb[2 * c], lo = bb[2 * c + 1], s;
                dd_acc(&hi, &lo, -2.0 * b1[2 * c], -2.0 * b1[2 * c + 1]);
                dd_acc(&hi, &lo, b2[2 * c], b2[2 * c + 1]);
                s = sumsq(cur + c * B + ra, p1 + c * B + o1, p2 + c * B + o2, rb - ra, hi + lo);
                if (dd)
                    dd_acc(&acc[2 * (t * C + c)], &acc[2 * (t * C + c) + 1], s, 0.0);
                else
                    acc[t * C + c] += s;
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

int sd_allan_push(sd_allan *a, const double *x, size_t nrows, size_t stride)
{
    const size_t C = a->cfg.channels, B = a->cfg.block;
    size_t r, c;
    for (r = 0; r < nrows; r++)
        for (c = 0; c < C; c++)
            if (!SD_FINITE(x[r * stride + c]))
                return SD_ERR_NAN;
    for (r = 0; r < nrows; r++) {
        const double *row = x + r * stride;
        const uint64_t k = a->np, b = k / B;
        const size_t rr = (size_t)(k % B);
        double *slot = a->ring + (size_t)(b % a->nslots) * C * B;
        if (k == 1)
            for (c = 0; c < C; c++)
                a->offset[c] = row[c];
        if (rr == 0) {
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
        } else {
            for (c = 0; c < C; c++) {
                a->local[c] += row[c] - a->offset[c];
                slot[c * B + rr] = a->local[c];
            }
        }
        a->np = k + 1;
        if (rr == 0) {
            fine_block(a, b - 1, B, a->sum, 1);
            coarse_block(a, b);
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
    fine_block(a, b, r1, out, 0);
    if (!avar)
        return;
    for (t = 0; t < T; t++) {
        const double m = (double)a->cfg.m[t];
        const uint64_t n = sd_allan_count(a, t);
        for (c = 0; c < C; c++)
            avar[t * C + c] = n ? out[t * C + c] / (2.0 * m * m * (double)n) : (double)NAN;
    }
}
