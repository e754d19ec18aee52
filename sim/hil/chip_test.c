/* hil_sim --chip-test: the virtual chips' register behaviour, driven at the
 * bus level without firmware (no CPU runs), printed as JSON for
 * tests/python/test_board_model.py to check against the datasheets. */
#include "chip_test.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "avr_twi.h"
#include "sen10724_board.h"

static int last_ack;
static uint8_t last_byte;

static void capture(struct avr_irq_t *irq, uint32_t value, void *param)
{
    avr_twi_msg_irq_t v;
    (void)irq;
    (void)param;
    v.u.v = value;
    if (v.u.twi.msg & TWI_COND_ACK)
        last_ack = 1;
    if (v.u.twi.msg & TWI_COND_READ)
        last_byte = v.u.twi.data;
}

static void msg(imu_bus *b, uint8_t m, uint8_t addr, uint8_t data)
{
    avr_raise_irq(b->irq + TWI_IRQ_OUTPUT, avr_twi_irq_msg(m, addr, data));
}

static int write_reg(imu_bus *b, uint8_t addr, uint8_t reg, uint8_t val)
{
    last_ack = 0;
    msg(b, TWI_COND_START, (uint8_t)(addr << 1), 0);
    int ok = last_ack;
    msg(b, TWI_COND_WRITE, (uint8_t)(addr << 1), reg);
    msg(b, TWI_COND_WRITE, (uint8_t)(addr << 1), val);
    msg(b, TWI_COND_STOP, (uint8_t)(addr << 1), 0);
    return ok;
}

/* pointer write, repeated START, n bytes; returns 0 on an address NACK */
static int read_regs(imu_bus *b, uint8_t addr, uint8_t reg, uint8_t *out, int n)
{
    last_ack = 0;
    msg(b, TWI_COND_START, (uint8_t)(addr << 1), 0);
    if (!last_ack)
        return 0;
    msg(b, TWI_COND_WRITE, (uint8_t)(addr << 1), reg);
    msg(b, TWI_COND_START, (uint8_t)(addr << 1 | 1), 0);
    for (int i = 0; i < n; i++) {
        msg(b, TWI_COND_READ | (i + 1 < n ? TWI_COND_ACK : 0), (uint8_t)(addr << 1 | 1), 0);
        out[i] = last_byte;
    }
    msg(b, TWI_COND_STOP, (uint8_t)(addr << 1 | 1), 0);
    return 1;
}

static void at(imu_bus *b, double t)
{
    b->avr->cycle = (avr_cycle_count_t)(t * b->avr->frequency);
}

static int be16(const uint8_t *p)
{
    return (int16_t)((uint16_t)p[0] << 8 | p[1]);
}

int chip_test(avr_t *avr)
{
    /* a constant rate and attitude: gyro (0.3, -0.5, 0.8) rad/s in the body frame */
    static double t[2] = {0.0, 10.0}, g[6] = {0.3, -0.5, 0.8, 0.3, -0.5, 0.8},
                  a[6] = {1.0, 2.0, -9.0, 1.0, 2.0, -9.0}, m[6] = {20, -5, 40, 20, -5, 40};
    traj_t tr = {2, t, g, a, m, 0};
    imu_imperf im;
    imu_bus bus;
    uint8_t r[16];
    int i;
    imu_imperf_preset(&im, "ideal", 0);
    imu_bus_init(&bus, avr, &tr, &im);
    bus.real_timing = 0;
    avr_irq_register_notify(bus.irq + TWI_IRQ_INPUT, capture, NULL);
    avr->frequency = 16000000;

    printf("{");
    /* ITG-3200 */
    at(&bus, 0.01);
    read_regs(&bus, BOARD_ITG_ADDR, 0x00, r, 1);
    printf("\"itg_who_am_i\": %d, ", r[0]);
    read_regs(&bus, BOARD_ITG_ADDR, 0x1B, r, 8);
    printf("\"itg_temp_out\": %d, ", be16(r));
    write_reg(&bus, BOARD_ITG_ADDR, 0x16, 0x18 | 3); /* FS_SEL = 3, DLPF 42 Hz */
    read_regs(&bus, BOARD_ITG_ADDR, 0x1D, r, 6);
    printf("\"itg_fs3\": [%d, %d, %d], ", be16(r), be16(r + 2), be16(r + 4));
    write_reg(&bus, BOARD_ITG_ADDR, 0x16, 0x00 | 3); /* FS_SEL = 0: reserved */
    read_regs(&bus, BOARD_ITG_ADDR, 0x1D, r, 6);
    printf("\"itg_fs0\": [%d, %d, %d], ", be16(r), be16(r + 2), be16(r + 4));
    write_reg(&bus, BOARD_ITG_ADDR, 0x16, 0x18 | 3);
    read_regs(&bus, BOARD_ITG_ADDR, 0x1D, r, 6);
    write_reg(&bus, BOARD_ITG_ADDR, 0x3E, 0x40); /* SLEEP */
    tr.gyr[0] = tr.gyr[3] = -1.0;                /* the motion changes... */
    at(&bus, 0.05);
    read_regs(&bus, BOARD_ITG_ADDR, 0x1D, r + 8, 6);
    printf("\"itg_sleep_frozen\": %d, ", !memcmp(r, r + 8, 6));
    write_reg(&bus, BOARD_ITG_ADDR, 0x3E, 0x00); /* awake: the new rate shows */
    read_regs(&bus, BOARD_ITG_ADDR, 0x1D, r + 8, 6);
    printf("\"itg_awake_changed\": %d, ", memcmp(r, r + 8, 6) != 0);
    write_reg(&bus, BOARD_ITG_ADDR, 0x3E, 0x80); /* H_RESET: registers to defaults */
    read_regs(&bus, BOARD_ITG_ADDR, 0x16, r, 1);
    printf("\"itg_reset_dlpf_fs\": %d, ", r[0]);

    /* HMC5883L: continuous mode at 75 Hz written at t = 0.1 s */
    at(&bus, 0.1);
    write_reg(&bus, BOARD_HMC_ADDR, 0x00, 0x18);
    write_reg(&bus, BOARD_HMC_ADDR, 0x02, 0x00);
    at(&bus, 0.1 + 0.020); /* before 2 / 75 Hz = 26.7 ms */
    read_regs(&bus, BOARD_HMC_ADDR, 0x03, r, 7);
    printf("\"hmc_early\": [%d, %d, %d], \"hmc_early_rdy\": %d, ", be16(r), be16(r + 2),
           be16(r + 4), r[6] & 1);
    at(&bus, 0.1 + 0.030);
    read_regs(&bus, BOARD_HMC_ADDR, 0x09, r, 1);
    printf("\"hmc_ready_rdy\": %d, ", r[0] & 1);
    read_regs(&bus, BOARD_HMC_ADDR, 0x03, r, 6);
    printf("\"hmc_xzy\": [%d, %d, %d], ", be16(r), be16(r + 2), be16(r + 4));
    read_regs(&bus, BOARD_HMC_ADDR, 0x09, r, 1);
    printf("\"hmc_rdy_after_read\": %d, ", r[0] & 1);
    /* plain increment: 16 bytes from register 0 run through the map */
    read_regs(&bus, BOARD_HMC_ADDR, 0x00, r, 16);
    printf("\"hmc_from_0\": [");
    for (i = 0; i < 16; i++)
        printf("%s%d", i ? ", " : "", r[i]);
    printf("], ");

    /* ADXL345 */
    read_regs(&bus, BOARD_ADXL_ADDR, 0x00, r, 1);
    printf("\"adxl_devid\": %d, ", r[0]);
    read_regs(&bus, BOARD_ADXL_ADDR, 0x32, r, 6);
    printf("\"adxl_standby\": [%d, %d, %d], ", r[0] | r[1] << 8, r[2] | r[3] << 8,
           r[4] | r[5] << 8);
    write_reg(&bus, BOARD_ADXL_ADDR, 0x31, 0x0B);
    write_reg(&bus, BOARD_ADXL_ADDR, 0x2D, 0x08);
    read_regs(&bus, BOARD_ADXL_ADDR, 0x32, r, 6);
    printf("\"adxl_xyz\": [%d, %d, %d], ", (int16_t)(r[0] | r[1] << 8), (int16_t)(r[2] | r[3] << 8),
           (int16_t)(r[4] | r[5] << 8));

    /* faults: a NACK window, and a bus held by a slave */
    bus.chips[1].nack_t0 = 0.2;
    bus.chips[1].nack_t1 = 0.3;
    at(&bus, 0.25);
    printf("\"gyr_nack_inside\": %d, ", !read_regs(&bus, BOARD_ITG_ADDR, 0x00, r, 1));
    at(&bus, 0.31);
    printf("\"gyr_ack_after\": %d, ", read_regs(&bus, BOARD_ITG_ADDR, 0x00, r, 1));
    imu_bus_stick(&bus, 3);
    printf("\"stuck_acc_nack\": %d", !read_regs(&bus, BOARD_ADXL_ADDR, 0x00, r, 1));
    printf("}\n");
    return 0;
}
