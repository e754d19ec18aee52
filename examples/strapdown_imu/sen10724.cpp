// Register-level drivers of the SEN-10724's three chips (datasheet names).
#include "sen10724.h"

#include <Arduino.h>
#include <sd_protocol.h>

#include "twi_master.h"

// ADXL345 (datasheet rev. E)
#define ADXL_DEVID 0x00 // reads 0xE5
#define ADXL_BW_RATE 0x2C
#define ADXL_POWER_CTL 0x2D   // bit 3 Measure
#define ADXL_DATA_FORMAT 0x31 // bit 3 FULL_RES, bits 1:0 range
#define ADXL_DATAX0 0x32      // X0 X1 Y0 Y1 Z0 Z1, little-endian
// ITG-3200 (PS-ITG-3200A-00-01.4)
#define ITG_WHO_AM_I 0x00 // bits 6:1 = 110100b
#define ITG_SMPLRT_DIV 0x15
#define ITG_DLPF_FS 0x16     // bits 4:3 FS_SEL (3 = +-2000 deg/s), 2:0 DLPF_CFG
#define ITG_GYRO_XOUT_H 0x1D // XH XL YH YL ZH ZL, big-endian
#define ITG_PWR_MGM 0x3E     // CLK_SEL 1 = PLL on the X gyro
// HMC5883L (datasheet rev. E)
#define HMC_CRA 0x00        // bits 4:2 data output rate
#define HMC_CRB 0x01        // bits 7:5 gain
#define HMC_MODE 0x02       // 0 = continuous measurement
#define HMC_DATA_X_MSB 0x03 // X MSB, X LSB, Z MSB, Z LSB, Y MSB, Y LSB
#define HMC_STATUS 0x09     // bit 0 RDY
#define HMC_ID_A 0x0A       // 'H' '4' '3'

// Mounting on the SEN-10724 (docs/firmware.md, "Body frame"; Razor AHRS's
// Sensors.ino and FreeIMU's SEN_10724 path): chip axes -> body axes
// (x forward, y right, z down). The ADXL345 and ITG-3200 are parallel:
// body = (-Y, -X, -Z) of the chip; the HMC5883L is turned 90 degrees about z
// against them: body = (X, -Y, -Z). Both are rotations (det +1).
__attribute__((noinline)) static int16_t neg(int16_t v)
{
    return v == -32768 ? (int16_t)32767 : (int16_t)-v; // -(-32768) saturates
}

static void mount_acc_gyr(int16_t *out, int16_t x, int16_t y, int16_t z)
{
    out[0] = neg(y);
    out[1] = neg(x);
    out[2] = neg(z);
}

static void mount_mag(int16_t *out, int16_t x, int16_t y, int16_t z)
{
    out[0] = x;
    out[1] = neg(y);
    out[2] = neg(z);
}

// Every transfer ends with a STOP, also a failed one (the chip lets go).
static bool write_reg(uint8_t addr, uint8_t reg, uint8_t val)
{
    const uint8_t b[2] = {reg, val};
    bool ok = twim_start(addr, false) && twim_write(b, 2);
    twim_stop();
    return ok;
}

// Register pointer, then a repeated START into the read: the datasheets'
// burst read; the chips auto-increment through the n registers.
static bool read_regs(uint8_t addr, uint8_t reg, uint8_t *buf, uint8_t n)
{
    bool ok = twim_start(addr, false) && twim_write(&reg, 1) && twim_start(addr, true) &&
              twim_read(buf, n);
    twim_stop();
    return ok;
}

uint8_t sen10724_begin(uint16_t rate_hz)
{
    uint8_t found = 0, b[3];
    // a slave left mid-transfer by a reset (the Uno's DTR) holds SDA low until
    // clocked out; then 400 kHz, bounded waits: a missing chip must not hang
    twi_recover();

    // Output data rates at about twice the sample rate (anti-aliasing by the
    // chips' own filters). ADXL345 rate code 0x08 = 25 Hz, doubling per step.
    uint8_t adxl_rate = 0x09; // 50 Hz ODR
    while (adxl_rate < 0x0C && (25u << (adxl_rate - 0x08)) < 2u * rate_hz)
        adxl_rate++;
    if (read_regs(ADXL345_ADDR, ADXL_DEVID, b, 1) && b[0] == 0xE5 &&
        write_reg(ADXL345_ADDR, ADXL_DATA_FORMAT, 0x0B) && // FULL_RES, +-16 g
        write_reg(ADXL345_ADDR, ADXL_BW_RATE, adxl_rate) &&
        write_reg(ADXL345_ADDR, ADXL_POWER_CTL, 0x08))
        found |= SEN_CHIP_ACC;

    // ITG-3200: 1 kHz internal rate with the DLPF on; ODR = 1 kHz / (div + 1)
    uint16_t div = 1000u / (2u * (rate_hz ? rate_hz : 1u));
    uint8_t dlpf = rate_hz <= 50 ? 4 : (rate_hz <= 100 ? 3 : 2); // 20, 42, 98 Hz
    if (read_regs(ITG3200_ADDR, ITG_WHO_AM_I, b, 1) && (b[0] & 0x7E) == 0x68 &&
        write_reg(ITG3200_ADDR, ITG_PWR_MGM, 0x01) &&
        write_reg(ITG3200_ADDR, ITG_DLPF_FS, (uint8_t)(0x18 | dlpf)) &&
        write_reg(ITG3200_ADDR, ITG_SMPLRT_DIV, (uint8_t)(div > 0 ? div - 1 : 0)))
        found |= SEN_CHIP_GYR;

    // HMC5883L: 75 Hz continuous (its fastest), no averaging, gain 1
    if (read_regs(HMC5883L_ADDR, HMC_ID_A, b, 3) && b[0] == 'H' && b[1] == '4' && b[2] == '3' &&
        write_reg(HMC5883L_ADDR, HMC_CRA, 0x18) && write_reg(HMC5883L_ADDR, HMC_CRB, 0x20) &&
        write_reg(HMC5883L_ADDR, HMC_MODE, 0x00))
        found |= SEN_CHIP_MAG;
    // continuous mode's first data comes ~2 / f_DO (27 ms at 75 Hz) after the
    // mode write: wait for the status register's RDY bit, at most 50 ms
    for (uint8_t i = 0; i < 50 && (found & SEN_CHIP_MAG); i++) {
        if (read_regs(HMC5883L_ADDR, HMC_STATUS, b, 1) && (b[0] & 0x01))
            break;
        delay(1);
    }
    delay(2); // the ADXL345's and ITG-3200's first conversions at their ODR
    return found;
}

uint8_t sen10724_read(struct sen10724_raw *r)
{
    uint8_t b[6], st = 0;
    int16_t v[3];
    if (read_regs(ADXL345_ADDR, ADXL_DATAX0, b, 6)) {
        for (uint8_t i = 0; i < 3; i++)
            v[i] = (int16_t)((uint16_t)b[2 * i] | ((uint16_t)b[2 * i + 1] << 8));
        mount_acc_gyr(r->c + SEN_ACC, v[0], v[1], v[2]);
    } else {
        st |= SD_ST_ACC_ERR;
    }
    if (read_regs(ITG3200_ADDR, ITG_GYRO_XOUT_H, b, 6)) {
        for (uint8_t i = 0; i < 3; i++)
            v[i] = (int16_t)(((uint16_t)b[2 * i] << 8) | b[2 * i + 1]);
        mount_acc_gyr(r->c + SEN_GYR, v[0], v[1], v[2]);
    } else {
        st |= SD_ST_GYR_ERR;
    }
    if (read_regs(HMC5883L_ADDR, HMC_DATA_X_MSB, b, 6)) {
        int16_t x = (int16_t)(((uint16_t)b[0] << 8) | b[1]);
        int16_t z = (int16_t)(((uint16_t)b[2] << 8) | b[3]);
        int16_t y = (int16_t)(((uint16_t)b[4] << 8) | b[5]);
        if (x == -4096 || y == -4096 || z == -4096)
            st |= SD_ST_MAG_OVF;
        mount_mag(r->c + SEN_MAG, x, y, z);
    } else {
        st |= SD_ST_MAG_ERR;
    }
    // a failed transfer may have left a slave holding SDA (a reset mid-read):
    // clock it out, so the next sample finds a free bus
    if (st & (SD_ST_ACC_ERR | SD_ST_GYR_ERR | SD_ST_MAG_ERR))
        twi_recover();
    return st;
}
