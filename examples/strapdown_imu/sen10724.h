// SparkFun SEN-10724 (9DOF sensor stick) on the Uno's I2C bus:
// ADXL345 accelerometer (0x53), ITG-3200 gyro (0x68), HMC5883L magnetometer (0x1E).
#ifndef SEN10724_H
#define SEN10724_H

#include <stdint.h>

#define ADXL345_ADDR 0x53
#define ITG3200_ADDR 0x68
#define HMC5883L_ADDR 0x1E

// Datasheet scale factors for the ranges set in sen10724_begin():
// ADXL345 full resolution: 3.9 mg/LSB at every range (datasheet table 1);
// ITG-3200 FS_SEL=3 (+-2000 deg/s): 14.375 LSB/(deg/s);
// HMC5883L gain 1 (+-1.3 Ga): 1090 LSB/Gauss, 1 Gauss = 100 uT.
#define SEN_ACC_LSB (0.0039f * 9.80665f)             // m/s^2 per count
#define SEN_GYR_LSB (3.14159265f / 180.0f / 14.375f) // rad/s per count
#define SEN_MAG_LSB (100.0f / 1090.0f)               // uT per count

#define SEN_CHIP_ACC 0x01
#define SEN_CHIP_GYR 0x02
#define SEN_CHIP_MAG 0x04

// counts in the board's body frame (x forward, y right, z down; each chip's
// mounting applied, the magnetometer's X, Z, Y registers reordered): x, y, z
// of acc, gyr, mag, the order of the protocol's frames
struct sen10724_raw {
    int16_t c[9];
};
#define SEN_ACC 0
#define SEN_GYR 3
#define SEN_MAG 6

// Checks each chip's identity, sets ranges and output data rates for a
// sample rate of rate_hz; returns the SEN_CHIP_* bits of the chips found.
uint8_t sen10724_begin(uint16_t rate_hz);
// One burst read of each chip; returns SD_ST_* status bits (sd_protocol.h).
uint8_t sen10724_read(struct sen10724_raw *r);

#endif
