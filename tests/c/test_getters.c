/* The getters are what a user reads (docs/filters.md, C API): before the first
 * usable sample they say so (SD_ERR_NOT_INIT, identity / zero); after it the
 * mekf's getter returns the output (the state propagated over the output timing,
 * f->q_out), not the raw state f->q. A getter that returned f->q fails here. */
#include "check.h"
#include "sd_ekf.h"
#include "sd_ekf_rw.h"
#include "sd_kinematics.h"
#include "sd_mekf.h"
#include "sd_triad.h"

static const sd_real ACC[3] = {0, 0, -9.80665}, MAG[3] = {20, 0, 40}, GYR[3] = {0, 0, 0.5};

static void test_ekfs(void)
{
    sd_ekf_params p;
    sd_ekf f;
    sd_ekf_rw g;
    sd_triad_ref ref;
    sd_real q[4], b[3], acc_ref[3] = {0, 0, -9.80665}, mag_ref[3] = {20, 0, 40};
    sd_triad_ref_init(&ref, acc_ref, mag_ref, SD_TRIAD_BALANCED);
    sd_kf_default_params(&p);
    CHECK(sd_ekf_init(&f, &p) == SD_OK && sd_ekf_rw_init(&g, &p) == SD_OK);
    CHECK(sd_ekf_get_quat(&f, q) == SD_ERR_NOT_INIT && q[0] == 1 && q[3] == 0);
    CHECK(sd_ekf_rw_get_bias(&g, b) == SD_ERR_NOT_INIT && b[2] == 0);
    sd_ekf_step(&f, &ref, GYR, ACC, MAG, 0);
    sd_ekf_rw_step(&g, &ref, GYR, ACC, MAG, 0);
    CHECK(sd_ekf_get_quat(&f, q) == SD_OK);
    CHECK_NEAR(q[0], f.q[0], 0);
    CHECK_NEAR(q[3], f.q[3], 0);
    CHECK(sd_ekf_rw_get_quat(&g, q) == SD_OK && q[0] == g.x[0]);
    CHECK(sd_ekf_rw_get_bias(&g, b) == SD_OK && b[2] == g.x[6]);
}

static void test_mekf_output_is_not_the_state(void)
{
    sd_mekf_params p;
    sd_mekf f;
    sd_real q[4], b[3], mag_ref[3] = {20, 0, 40};
    int k;
    sd_mekf_default_params(&p);
    p.latency = SD_C(0.02); /* output 20 ms ahead of the state */
    CHECK(sd_mekf_init(&f, &p, mag_ref, -1) == SD_OK);
    CHECK(sd_mekf_get_quat(&f, q) == SD_ERR_NOT_INIT && q[0] == 1);
    for (k = 0; k < 100; k++)
        sd_mekf_step(&f, GYR, ACC, MAG, k ? SD_C(0.02) : 0);
    CHECK(sd_mekf_get_quat(&f, q) == SD_OK);
    for (k = 0; k < 4; k++)
        CHECK_NEAR(q[k], f.q_out[k], 0);
    CHECK(SD_FABS(q[3] - f.q[3]) > TOL(1e-4, 1e-4)); /* about 0.5 rad/s x 20 ms / 2 apart */
    CHECK(sd_mekf_get_bias(&f, b) == SD_OK && b[0] == f.b[0] && b[2] == f.b[2]);
}

static void test_gyro(void)
{
    sd_gyro g;
    sd_real q[4], q0[4] = {0, 1, 0, 0};
    sd_gyro_init(&g);
    CHECK(sd_gyro_get_quat(&g, q) == SD_ERR_NOT_INIT && q[0] == 1);
    sd_gyro_set(&g, q0);
    CHECK(sd_gyro_get_quat(&g, q) == SD_OK && q[1] == 1);
}

int main(void)
{
    test_ekfs();
    test_mekf_output_is_not_the_state();
    test_gyro();
    return check_done("getters");
}
