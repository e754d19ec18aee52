/* The SparkFun SEN-10724 (9DOF sensor stick) as built: per chip its I2C
 * address, identity registers, scale, byte order and its mounting rotation
 * into the board's body frame (docs/firmware.md, "Body frame").
 *
 * Written from the board's documentation and the widely used firmware for
 * it, not from this project's driver:
 *  - Razor AHRS (Razor-AHRS/razor-9dof-ahrs, Arduino/Razor_AHRS/Sensors.ino):
 *    accelerometer body = (Ay, Ax, Az) as a *gravity* vector, i.e. specific
 *    force f = (-Ay, -Ax, -Az); gyro = (-Gy, -Gx, -Gz); its HW__VERSION_CODE
 *    == 10724 branch: magnetometer = (Mx, -My, -Mz), registers read X, Z, Y.
 *  - FreeIMU (Fabio-Varesano-Association/freeimu, libraries/FreeIMU/FreeIMU.cpp,
 *    SEN_10724): in the ADXL345/ITG-3200 frame the field is (My, -Mx, Mz);
 *    the same physical mounting (HMC5883L turned 90 deg about z).
 *  - Datasheets: ADXL345 rev. E, ITG-3200 PS-ITG-3200A-00-01.4, HMC5883L rev. E.
 *
 * MOUNT_* maps chip axes to body axes: v_body = M v_chip; every M is a
 * proper rotation (det +1). The virtual board applies the transpose. */
#ifndef SEN10724_BOARD_H
#define SEN10724_BOARD_H

/* ADXL345: SDO/ALT ADDRESS low on the stick -> 0x53 (0xA6 write) */
#define BOARD_ADXL_ADDR 0x53
#define BOARD_ADXL_DEVID 0xE5   /* register 0x00 */
#define BOARD_ADXL_LSB_G 0.0039 /* full resolution: 3.9 mg/LSB (typ.) */
/* data 0x32..0x37: X0 X1 Y0 Y1 Z0 Z1, little-endian */

/* ITG-3200: AD0 low -> 0x68 */
#define BOARD_ITG_ADDR 0x68
#define BOARD_ITG_WHO_AM_I 0x68          /* register 0x00, bits 6:1 = 110100b */
#define BOARD_ITG_LSB_DPS (1.0 / 14.375) /* FS_SEL = 3: 14.375 LSB/(deg/s) */
/* data 0x1B..0x22: TEMP_OUT, X, Y, Z, big-endian */

/* HMC5883L: fixed address 0x1E */
#define BOARD_HMC_ADDR 0x1E
/* identity A/B/C at 10..12 = 'H' '4' '3'; gain 1 (CRB 0x20) = 1090 LSB/Gauss;
 * data 3..8: X MSB, X LSB, Z MSB, Z LSB, Y MSB, Y LSB (note X, Z, Y) */

static const int MOUNT_ACC[3][3] = {{0, -1, 0}, {-1, 0, 0}, {0, 0, -1}};
static const int MOUNT_GYR[3][3] = {{0, -1, 0}, {-1, 0, 0}, {0, 0, -1}};
static const int MOUNT_MAG[3][3] = {{1, 0, 0}, {0, -1, 0}, {0, 0, -1}};

#endif
