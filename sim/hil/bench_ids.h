/* Ids of the timed sections of the bench ELF (sim/hil/bench_main.c);
 * shared with the harness, which prints them by name. */
#ifndef BENCH_IDS_H
#define BENCH_IDS_H

#define BENCH_SECTIONS(X)                                                                          \
    X(0, empty)           /* call overhead of the markers: subtracted */                           \
    X(1, triad)           /* sd_triad */                                                           \
    X(2, ekf_step)        /* mode table: sd_ekf_step (TRIAD + predict + update) */                 \
    X(3, ekf_rw_step)     /* mode table: sd_ekf_rw_step (TRIAD + predict + update) */              \
    X(4, ekf_predict)     /* sd_ekf_predict */                                                     \
    X(5, ekf_update)      /* sd_ekf_update = sd_kf_quat_update(n = 4) */                           \
    X(6, ekf_rw_predict)  /* sd_ekf_rw_predict */                                                  \
    X(7, ekf_rw_update)   /* sd_ekf_rw_update = sd_kf_quat_update(n = 7) */                        \
    X(8, kin_transition)  /* sd_kin_transition */                                                  \
    X(10, triad_dcm)      /* sd_triad_dcm */                                                       \
    X(11, dcm_to_quat)    /* sd_dcm_to_quat */                                                     \
    X(12, quat_normalize) /* sd_quat_normalize */                                                  \
    X(14, fp_mul)         /* one float multiply (volatile operands) */                             \
    X(15, fp_add)         /* one float add */                                                      \
    X(16, fp_div)         /* one float divide */                                                   \
    X(17, fp_sqrt)        /* sqrtf */                                                              \
    X(18, mekf_step)      /* mode table: sd_mekf_step (bench_mekf.elf) */                          \
    X(19, mekf_steady)    /* the same after the start phase */                                     \
    X(20, mekf_drift)     /* the same with the persistent-innovation growth taken */

#define BENCH_MAX_ID 32

#endif
