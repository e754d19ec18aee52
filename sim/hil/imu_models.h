/* Virtual SEN-10724 chips on simavr's TWI bus: register models of the
 * ADXL345, ITG-3200 and HMC5883L, fed from a trajectory (canonical CSV,
 * SI units) at the simulated time of each read, sampled at each chip's
 * configured output data rate and quantised like the chip. */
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

struct imu_chip;
typedef struct imu_chip {
    const char *name;
    uint8_t addr;       /* 7-bit */
    uint8_t regs[64];
    uint8_t ptr;        /* register pointer */
    int selected, got_ptr;
    uint32_t reads, writes;
    void (*latch)(struct imu_chip *c, traj_t *tr, double t); /* fill data registers */
    uint8_t (*next_ptr)(struct imu_chip *c, uint8_t ptr);
    double t0; /* trajectory time at simulated time 0 */
    uint32_t saturated;
    int absent; /* never acknowledges: a missing or dead chip */
} imu_chip;

typedef struct {
    avr_t *avr;
    avr_irq_t *irq; /* our TWI input/output pair */
    traj_t *tr;
    double t0;
    imu_chip chips[3];
} imu_bus;

void imu_bus_init(imu_bus *bus, avr_t *avr, traj_t *tr);

#endif
