#ifndef CHIP_TEST_H
#define CHIP_TEST_H
#include "imu_models.h"
/* Drives the virtual chips at the bus level; prints JSON; returns 0. */
int chip_test(avr_t *avr);
#endif
