/* Bench ELF for the ATmega328P: times the core between marker calls with
 * interrupts off. The harness (hil_sim --bench) records avr->cycle when the
 * PC enters bench_begin / bench_end (id in r24). Inputs are a slow rotation
 * with a perturbed field, so every branch is the one taken in real use. */
#include <avr/interrupt.h>
#include <avr/sleep.h>
#include <stdint.h>
#include <strapdown.h>

#include "bench_ids.h"
#include "modes.h"

#define N_SAMPLES 24

void __attribute__((noinline, used)) bench_begin(uint8_t id)
{
    __asm__ __volatile__("" ::"r"(id));
}

void __attribute__((noinline, used)) bench_end(uint8_t id)
{
    __asm__ __volatile__("" ::"r"(id));
}

/* the specific force and field in the body frame of the true attitude qt (NED) */
static void observe(const sd_real qt[4], const sd_real mag_ref[3], sd_real acc[3], sd_real mag[3])
{
    sd_real qc[4], g_nav[3] = {SD_C(0.0), SD_C(0.0), SD_C(-9.81)};
    sd_quat_conj(qt, qc);
    sd_quat_rotate(qc, g_nav, acc);
    sd_quat_rotate(qc, mag_ref, mag);
}

/* the sketch's own mode table and filter state (one union per mode).
 * BENCH_MEKF: a second ELF times the mekf mode alone (with the EKFs it
 * would not fit the 32 KB flash). */
#ifdef BENCH_MEKF
static fw_filter mode_f[1];
#else
static fw_filter mode_f[2];
#endif
volatile float va = 1.2345f, vb = 0.98765f, vr;

int main(void)
{
    sd_triad_ref ref;
    sd_proto_config cfg;
    sd_real acc_ref[3], mag_ref[3] = {SD_C(20.0), SD_C(-1.5), SD_C(44.0)};
    sd_real qt[4] = {SD_C(1.0), SD_C(0.0), SD_C(0.0), SD_C(0.0)};
    sd_real w[3] = {SD_C(0.3), SD_C(-0.2), SD_C(0.5)}, dt = SD_C(0.02);
#ifdef BENCH_MEKF
    const fw_mode *m_mekf = fw_mode_find(SD_MODE_MEKF);
    sd_ekf ekf_buf, *ekf = &ekf_buf; /* only its P feeds the congruence timing */
#else
    const fw_mode *m_ekf = fw_mode_find(SD_MODE_EKF), *m_rw = fw_mode_find(SD_MODE_EKF_RW);
    sd_ekf *ekf = &mode_f[0].ekf;
    sd_ekf_rw *ekf_rw = &mode_f[1].ekf_rw;
#endif
    int k, i;

    cli();
    sd_frame_acc_ref(SD_FRAME_NED, acc_ref);
    sd_triad_ref_init(&ref, acc_ref, mag_ref, SD_TRIAD_BALANCED);
    sd_proto_config_defaults(&cfg);
    for (i = 0; i < 3; i++)
        cfg.mag_ref[i] = (float)mag_ref[i];
#ifdef BENCH_MEKF
    m_mekf->init(&mode_f[0], &cfg);
    {
        sd_ekf_params pe;
        sd_ekf_default_params(&pe);
        sd_ekf_init(ekf, &pe);
        sd_ekf_reset(ekf, qt);
    }
#else
    m_ekf->init(&mode_f[0], &cfg);
    m_rw->init(&mode_f[1], &cfg);
#endif

    bench_begin(0);
    bench_end(0);
    for (k = 0; k < N_SAMPLES; k++) {
        sd_real acc[3], mag[3], gyr[3], z[4], R[9], A[16], q[4];
        /* body-frame observations of the true attitude, slightly perturbed */
        observe(qt, mag_ref, acc, mag);
        acc[0] += SD_C(0.05) * (sd_real)(k % 3);
        mag[1] += SD_C(0.3) * (sd_real)(k % 5);
        for (i = 0; i < 3; i++)
            gyr[i] = w[i] + SD_C(0.01) * (sd_real)(k % 4);

        bench_begin(1);
        sd_triad(&ref, acc, mag, z);
        bench_end(1);
        bench_begin(10);
        sd_triad_dcm(&ref, acc, mag, R);
        bench_end(10);
        bench_begin(11);
        sd_dcm_to_quat(R, q);
        bench_end(11);
        bench_begin(12);
        sd_quat_normalize(q);
        bench_end(12);
        bench_begin(8);
        sd_kin_transition(gyr, dt, A);
        bench_end(8);
        /* (sd_kf.h internals are not timed here: they change with the core) */

#ifdef BENCH_MEKF
        bench_begin(18);
        m_mekf->step(&mode_f[0], &ref, gyr, acc, mag, dt, q);
        bench_end(18);
        (void)z;
#else
        if (k % 2 == 0 || !ekf->initialized) {
            /* the sketch's step through the mode table (TRIAD + predict +
             * update); the first call initialises and is skipped */
            bench_begin(2);
            m_ekf->step(&mode_f[0], &ref, gyr, acc, mag, dt, q);
            bench_end(2);
            bench_begin(3);
            m_rw->step(&mode_f[1], &ref, gyr, acc, mag, dt, q);
            bench_end(3);
        } else {
            /* the same work in pieces, on the live filters */
            bench_begin(4);
            sd_ekf_predict(ekf, gyr, dt);
            bench_end(4);
            bench_begin(5);
            sd_ekf_update(ekf, z);
            bench_end(5);
            bench_begin(6);
            sd_ekf_rw_predict(ekf_rw, gyr, dt);
            bench_end(6);
            bench_begin(7);
            sd_ekf_rw_update(ekf_rw, z);
            bench_end(7);
        }
#endif

        bench_begin(14);
        vr = va * vb;
        bench_end(14);
        bench_begin(15);
        vr = va + vb;
        bench_end(15);
        bench_begin(16);
        vr = va / vb;
        bench_end(16);
        bench_begin(17);
        vr = sqrtf(va);
        bench_end(17);

        sd_kin_step(qt, w, dt);
    }
#ifdef BENCH_MEKF
    /* past the start phase (acc_lp_tau = 3 s): the steady step (19), and the
     * step whose persistent heading innovation grows the heading and bias
     * variances (20: the innovation mean forced to 0.5 rad, its costliest path) */
    for (k = 0; k < 200; k++) {
        sd_real acc[3], mag[3], gyr[3], q[4];
        observe(qt, mag_ref, acc, mag);
        for (i = 0; i < 3; i++)
            gyr[i] = w[i];
        if (k < 184) {
            m_mekf->step(&mode_f[0], &ref, gyr, acc, mag, dt, q);
        } else if (k < 192) {
            bench_begin(19);
            m_mekf->step(&mode_f[0], &ref, gyr, acc, mag, dt, q);
            bench_end(19);
        } else {
            mode_f[0].mekf.nu_lp = SD_C(0.5);
            mode_f[0].mekf.P[14] = SD_C(1e-4);
            bench_begin(20);
            m_mekf->step(&mode_f[0], &ref, gyr, acc, mag, dt, q);
            bench_end(20);
        }
        sd_kin_step(qt, w, dt);
    }
#endif
    /* sleep with interrupts off: simavr stops here */
    sleep_enable();
    sleep_cpu();
    for (;;) {
    }
}
