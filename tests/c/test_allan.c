/* Streaming overlapping Allan variance against a direct double sum:
 * every block size, chunking, coarse (block-stride) clusters, exact integer
 * sums, NaN rejection and argument checks. */
#include "check.h"
#include "sd_allan.h"

#define NS 3000
/* rows hold NCMAX values; the first nc are the channels analysed (13 = 8 + 4 + 1:
 * every path of the vector prefix sums) */
#define NCMAX 13
static size_t nc = 3;

static double x[NS * NCMAX];
static double mem[200000];

static void run_b(size_t block, size_t batch, size_t fine_max, const size_t *m, size_t ntau,
                  size_t chunk, size_t n);

/* Direct S(m) over terms i = 0, stride, 2 stride, ... (stride 1: full overlap). */
static double direct(const double *v, size_t n, size_t c, size_t m, size_t stride, double *count)
{
    double s = 0.0;
    size_t i, j;
    *count = 0.0;
    for (i = 0; i + 2 * m <= n; i += stride) {
        double w1 = 0.0, w2 = 0.0;
        for (j = 0; j < m; j++) {
            w1 += v[(i + j) * NCMAX + c];
            w2 += v[(i + m + j) * NCMAX + c];
        }
        s += (w2 - w1) * (w2 - w1);
        *count += 1.0;
    }
    return s;
}

static void run(size_t block, size_t fine_max, const size_t *m, size_t ntau, size_t chunk, size_t n)
{
    run_b(block, 1, fine_max, m, ntau, chunk, n);
    run_b(block, 3, fine_max, m, ntau, chunk, n);
}

static void run_b(size_t block, size_t batch, size_t fine_max, const size_t *m, size_t ntau, size_t chunk, size_t n)
{
    sd_allan a;
    sd_allan_config cfg;
    double s[32 * NCMAX], av[32 * NCMAX];
    size_t i, t, c;
    cfg.channels = nc;
    cfg.ntau = ntau;
    cfg.m = m;
    cfg.block = block;
    cfg.fine_max = fine_max;
    cfg.batch = batch;
    CHECK(sd_allan_mem(&cfg) > 0 && sd_allan_mem(&cfg) <= sizeof mem / sizeof mem[0]);
    /* poison: a read of memory the engine has not written shows up as NaN */
    for (i = 0; i < sizeof mem / sizeof mem[0]; i++)
        mem[i] = NAN;
    CHECK_EQ_INT(sd_allan_init(&a, &cfg, mem, sizeof mem / sizeof mem[0]), SD_OK);
    for (i = 0; i < n; i += chunk) {
        size_t k = n - i < chunk ? n - i : chunk;
        CHECK_EQ_INT(sd_allan_push(&a, x + i * NCMAX, k, NCMAX), SD_OK);
        /* the result is available at any time and leaves the state alone */
        sd_allan_result(&a, s, NULL);
    }
    CHECK_EQ_INT((long)sd_allan_samples(&a), (long)n);
    sd_allan_result(&a, s, av);
    for (t = 0; t < ntau; t++) {
        size_t stride = m[t] <= fine_max ? 1 : block;
        for (c = 0; c < nc; c++) {
            double cnt, ref = direct(x, n, c, m[t], stride, &cnt);
            if ((long)sd_allan_count(&a, t) != (long)cnt)
                fprintf(stderr, "block %zu batch %zu fine_max %zu m %zu chunk %zu n %zu\n", block, batch,
                        fine_max, m[t], chunk, n);
            CHECK_EQ_INT((long)sd_allan_count(&a, t), (long)cnt);
            CHECK_NEAR(s[t * nc + c], ref, 1e-9 * ref + 1e-300);
            if (cnt > 0)
                CHECK_NEAR(av[t * nc + c], ref / (2.0 * m[t] * m[t] * cnt), 1e-9 * av[t * nc + c]);
            else
                CHECK(av[t * nc + c] != av[t * nc + c]);
        }
    }
}

int main(void)
{
    static const size_t m[] = {1, 2, 3, 5, 8, 16, 37, 64, 100, 256, 600, 1024};
    static const size_t mc[] = {1, 2, 4, 8, 16, 32, 64, 128, 256, 512, 1024};
    const size_t nt = sizeof m / sizeof m[0];
    sd_allan a;
    sd_allan_config cfg;
    size_t i, c, blocks[] = {1, 7, 64, 1000};
    double s[16 * NCMAX];

    /* white noise + a drift + a large offset (sums stay sound) */
    for (i = 0; i < NS; i++)
        for (c = 0; c < NCMAX; c++)
            x[i * NCMAX + c] = (c == 2 ? 9.81 : 0.0) + 1e-3 * (double)i / NS + check_normal() * (c + 1);

    for (i = 0; i < 4; i++) {
        run(blocks[i], 1024, m, nt, 1, NS);
        run(blocks[i], 1024, m, nt, 333, NS);
        run(blocks[i], 1024, m, nt, NS, NS);
        run(blocks[i], 1024, m, nt, 50, 1500); /* 600, 1024 too long for the record */
    }
    /* coarse clusters (multiples of the block) use block starts only */
    run(8, 16, mc, 11, 100, NS);
    run(4, 2, mc, 11, 1, NS);
    run(1, 0, mc, 11, 77, NS); /* every cluster coarse, stride 1 = full overlap */

    /* 13 channels: the vector prefix sums' 8-, 4- and 1-channel paths (writing
     * channels 0-3 into 4-7 fails here, not with 3 channels); blocks longer than the
     * 1024-row tile, so tiles end inside a block and clusters change source block
     * inside a tile (dropping either cut at m % block or 2m % block fails here) */
    nc = NCMAX;
    run(64, 1024, m, nt, 333, NS);
    run(2500, 1024, m, nt, 1, NS);
    run(2500, 1024, m, nt, 1777, NS);
    run(1100, 1024, m, nt, 50, 2900);
    nc = 3;

    /* integer counts: sums exact, so the result is bit-identical to the direct one */
    for (i = 0; i < NS; i++)
        for (c = 0; c < NCMAX; c++)
            x[i * NCMAX + c] = (double)((long)(check_normal() * 3000.0) + 20000 * (long)c);
    cfg.channels = nc;
    cfg.ntau = 6;
    cfg.m = m;
    cfg.block = 64;
    cfg.fine_max = 1000;
    cfg.batch = 16;
    CHECK_EQ_INT(sd_allan_init(&a, &cfg, mem, sizeof mem / sizeof mem[0]), SD_OK);
    CHECK_EQ_INT(sd_allan_push(&a, x, NS, NCMAX), SD_OK);
    sd_allan_result(&a, s, NULL);
    for (i = 0; i < 6; i++)
        for (c = 0; c < nc; c++) {
            double cnt, ref = direct(x, NS, c, m[i], 1, &cnt);
            CHECK(s[i * nc + c] == ref);
        }

    /* NaN anywhere in a chunk: rejected, state untouched */
    x[5 * nc + 1] = NAN;
    CHECK_EQ_INT(sd_allan_push(&a, x, 10, nc), SD_ERR_NAN);
    CHECK_EQ_INT((long)sd_allan_samples(&a), NS);
    x[5 * nc + 1] = INFINITY;
    CHECK_EQ_INT(sd_allan_push(&a, x, 10, nc), SD_ERR_NAN);

    /* bad configurations */
    cfg.fine_max = 2; /* 3 > fine_max but not a multiple of the block */
    CHECK(sd_allan_mem(&cfg) == 0);
    CHECK_EQ_INT(sd_allan_init(&a, &cfg, mem, sizeof mem / sizeof mem[0]), SD_ERR_ARG);
    cfg.fine_max = 1000;
    CHECK_EQ_INT(sd_allan_init(&a, &cfg, mem, 10), SD_ERR_ARG);
    cfg.batch = 0;
    CHECK(sd_allan_mem(&cfg) == 0);
    cfg.batch = 16;
    {
        static const size_t bad[] = {2, 2};
        cfg.m = bad;
        cfg.ntau = 2;
        CHECK(sd_allan_mem(&cfg) == 0);
        cfg.m = m;
        cfg.channels = 0;
        CHECK(sd_allan_mem(&cfg) == 0);
    }
    return check_done("test_allan");
}
