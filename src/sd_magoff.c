#include "sd_magoff.h"

void sd_magoff_init(sd_magoff *t)
{
    int i;
    for (i = 0; i < 16; i++)
        t->P[i] = SD_C(0.0);
    t->o[0] = t->o[1] = t->o[2] = t->c = SD_C(0.0);
    t->nr = t->vr = t->nc = t->vc = SD_C(0.0);
    t->use = t->started = 0;
}

int sd_magoff_step(sd_magoff *t, const sd_real mag[3], sd_real dt, sd_real rw, sd_real noise,
                   sd_real gate, sd_real tau)
{
    sd_real H[4], PH[4], y, s, k, b2, sd, nr, nc, d[3], a;
    int i, j, use;
    H[0] = SD_C(2.0) * mag[0];
    H[1] = SD_C(2.0) * mag[1];
    H[2] = SD_C(2.0) * mag[2];
    H[3] = SD_C(1.0);
    y = (mag[0] * mag[0] + mag[1] * mag[1] + mag[2] * mag[2]);
    nr = SD_SQRT(y);
    if (!t->started) {
        /* no offset known: o = 0 within |B|, c = |m|^2 */
        b2 = y;
        t->c = y;
        for (i = 0; i < 3; i++)
            t->P[5 * i] = b2;
        t->P[15] = SD_C(4.0) * b2 * b2;
        t->nr = t->nc = nr;
        t->started = 1;
        return 0;
    }
    b2 = t->c + t->o[0] * t->o[0] + t->o[1] * t->o[1] + t->o[2] * t->o[2]; /* |B|^2 */
    if (!(b2 > SD_C(0.0)))
        b2 = y;
    /* the offset walks; c with it (|o|^2 changes by 2 o.do) */
    for (i = 0; i < 3; i++)
        t->P[5 * i] += rw * rw * b2 * dt;
    t->P[15] += SD_C(4.0) * rw * rw * b2 * b2 * dt;
    s = SD_C(4.0) * y * noise * noise * b2; /* var of |m|^2: (2 |m| noise |B|)^2 */
    for (i = 0; i < 4; i++) {
        PH[i] = SD_C(0.0);
        for (j = 0; j < 4; j++)
            PH[i] += t->P[4 * i + j] * H[j];
    }
    for (i = 0; i < 4; i++)
        s += H[i] * PH[i];
    k = (y - (H[0] * t->o[0] + H[1] * t->o[1] + H[2] * t->o[2] + t->c)) / s;
    for (i = 0; i < 3; i++)
        t->o[i] += PH[i] * k;
    t->c += PH[3] * k;
    for (i = 0; i < 4; i++)
        for (j = 0; j < 4; j++)
            t->P[4 * i + j] -= PH[i] * PH[j] / s;
    /* consistency of the norm, raw and corrected, over tau */
    for (i = 0; i < 3; i++)
        d[i] = mag[i] - t->o[i];
    nc = SD_SQRT(d[0] * d[0] + d[1] * d[1] + d[2] * d[2]);
    a = dt / (tau + dt);
    t->nr += a * (nr - t->nr);
    t->nc += a * (nc - t->nc);
    t->vr += a * ((nr - t->nr) * (nr - t->nr) - t->vr);
    t->vc += a * ((nc - t->nc) * (nc - t->nc) - t->vc);
    sd = t->P[0];
    if (t->P[5] > sd)
        sd = t->P[5];
    if (t->P[10] > sd)
        sd = t->P[10];
    /* in use: the offset known to noise |B| and the corrected norm 3x steadier than a raw
     * one that is disturbed; out: the raw field as steady again */
    use = t->use;
    if (!use)
        use = sd < noise * noise * b2 && SD_C(9.0) * t->vc < t->vr &&
              t->vr > gate * gate * t->nr * t->nr;
    else
        use = t->vc < t->vr && sd < SD_C(4.0) * noise * noise * b2;
    if (use == t->use)
        return 0;
    t->use = use;
    return 1;
}
