/* WebAssembly entry points of the C core (every C file of src/ compiled for wasm32 by mk/view.mk):
 * the batch filters on arrays the caller placed in the module's memory (sd_wasm_alloc),
 * with the core's default parameters, float32 (sd_real = float), as the host's
 * strapdown._core32 runs them. */
#include <stdlib.h>

#include "sd_batch.h"

void *sd_wasm_alloc(size_t n) { return malloc(n); }
void sd_wasm_free(void *p) { free(p); }

/* filter: 0 triad, 1 ekf, 2 ekf_rw; returns 0, or -1 for unusable references */
int sd_wasm_run(int filter, size_t n, const float *t, const float *gyr, const float *acc,
                const float *mag, const float *acc_ref, const float *mag_ref, int method, float *q,
                unsigned char *flags)
{
    sd_triad_ref ref;
    if (sd_triad_ref_init(&ref, acc_ref, mag_ref, (sd_triad_method)method) != 0)
        return -1;
    if (filter == 0) {
        sd_batch_triad(&ref, n, acc, mag, q, flags);
    } else if (filter == 1) {
        sd_ekf_params p;
        sd_ekf f;
        sd_ekf_default_params(&p);
        sd_ekf_init(&f, &p);
        sd_batch_ekf(&f, &ref, n, t, gyr, acc, mag, q, flags);
    } else if (filter == 2) {
        sd_ekf_rw_params p;
        sd_ekf_rw f;
        sd_ekf_rw_default_params(&p);
        sd_ekf_rw_init(&f, &p);
        sd_batch_ekf_rw(&f, &ref, n, t, gyr, acc, mag, q, NULL, flags);
    } else {
        return -1;
    }
    return 0;
}
