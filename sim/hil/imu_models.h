/* Virtual SEN-10724 chips on simavr's TWI bus: register models of the
 * ADXL345, ITG-3200 and HMC5883L, fed from a trajectory (canonical CSV,
 * SI units, body frame of docs/firmware.md) at the simulated time of each
 * read. Each chip sees the trajectory in its own axes (the board's mounting,
 * sen10724_board.h, inverted), with its datasheet imperfections, sampled at
 * its configured output data rate and quantised like the chip. */
#ifndef IMU_MODELS_H
#define IMU_MODELS_H

#include <stddef.h>
#include <stdint.h>

#include "sim_avr.h"

typedef struct {
    size_t n;
    double *t, *gyr, *acc, *mag; /* n, n*3 (rad/s, m/s^2, uT) */
    size_t cursor;
} traj_t;

/* Returns 0, or -1 with a message on stderr. */
int traj_load(traj_t *tr, const char *path);
/* Linear interpolation at time t (clamped to the ends); out[9] = gyr, acc, mag */
void traj_sample(traj_t *tr, double t, double out[9]);

/* Imperfections of one board. Chip-level terms in the chip's own axes
 * (out = S v_chip + offset + noise), board-level iron in the body frame
 * (m' = soft m + hard, before the mounting). */
typedef struct {
    double gyr_zro[3];  /* ITG-3200 zero-rate output, rad/s */
    double gyr_s[3][3]; /* sensitivity (diagonal) and cross-axis terms */
    double acc_off[3];  /* ADXL345 0 g offset, m/s^2 */
    double acc_s[3][3];
    double mag_s[3][3];                     /* HMC5883L gain error and cross-axis */
    double mag_hard[3];                     /* board hard iron, uT, body frame */
    double mag_soft[3][3];                  /* board soft iron, body frame */
    double noise_gyr, noise_acc, noise_mag; /* rms per conversion, SI */
    double temp_c;                          /* die temperature (ITG-3200 TEMP_OUT) */
    uint64_t rng;                           /* noise state (xorshift64*) */
} imu_imperf;

/* preset: "ideal" (none: exact chips, for unit tests), "published" (the
 * default: a real board's published offsets, gyro -2.9 / 6.7 / -1.3 deg/s
 * and accelerometer -25 / +42 / -125 mg in the body frame, and seeded
 * datasheet-typical sensitivity, cross-axis and noise), "datasheet" (every
 * term drawn, seeded, within the datasheets' limits, board iron included).
 * Returns 0, or -1 for an unknown preset. */
int imu_imperf_preset(imu_imperf *im, const char *preset, uint64_t seed);

struct imu_bus;
typedef struct imu_chip {
    const char *name;
    uint8_t addr; /* 7-bit */
    uint8_t regs[64];
    uint8_t ptr; /* register pointer */
    int selected, got_ptr, reading;
    uint32_t reads, writes;
    void (*latch)(struct imu_chip *c, struct imu_bus *bus, double t); /* fill data registers */
    uint8_t (*next_ptr)(struct imu_chip *c, uint8_t ptr);
    uint8_t (*read_reg)(struct imu_chip *c, uint8_t ptr);
    void (*wrote)(struct imu_chip *c, struct imu_bus *bus, uint8_t reg, double t);
    double t_ready; /* HMC5883L: first conversion of continuous mode */
    double t_conv;  /* HMC5883L: time of the conversion in the data registers */
    uint32_t saturated;
    int absent;              /* never acknowledges: a missing or dead chip */
    double nack_t0, nack_t1; /* does not acknowledge in [t0, t1) s (a fault) */
    uint32_t nacked;
} imu_chip;

typedef struct imu_bus {
    avr_t *avr;
    avr_irq_t *irq; /* our TWI input/output pair */
    traj_t *tr;
    double t0; /* trajectory time at simulated time 0 */
    imu_imperf im;
    imu_chip chips[3];
    /* a slave holding SDA low: no chip answers until `stuck` SCL clocks
     * have been seen with the TWI off (bus recovery), then SDA is free */
    int stuck;
    uint64_t stuck_cleared_cycle;
    uint32_t scl_clocks;
    int scl_level;
    avr_irq_t *sda_pin;
    /* bus traffic, for the 400 kHz timing (9 bit times per byte, 1 per
     * START/STOP) against what simavr took */
    uint64_t bits;
    uint64_t bytes, transfers;
    uint64_t sim_cycles, start_cycle; /* simulated time from START to STOP */
    int in_transfer;
    /* real bus timing: simavr 1.6 completes a TWI step within a few cycles
     * whatever the bit rate; with real_timing each step also takes its bits
     * at the TWBR/TWPS bit rate (the CPU is held, as a polling master waits
     * for TWINT): START + address 10 bits, a byte 9, STOP 1 */
    int real_timing;
    uint64_t held_cycles;
} imu_bus;

void imu_bus_init(imu_bus *bus, avr_t *avr, traj_t *tr, const imu_imperf *im);
/* Holds SDA low from now on until `clocks` SCL pulses (1..9) clock it out. */
void imu_bus_stick(imu_bus *bus, int clocks);
/* Called after every instruction: follows SCL while the TWI is off. */
void imu_bus_poll(imu_bus *bus);
/* A reset of the MCU: a chip in the middle of a read burst keeps SDA low;
 * returns that chip's name, or NULL. */
const char *imu_bus_mcu_reset(imu_bus *bus);

#endif
