// Minimal polling TWI (I2C) master for the ATmega328P: no interrupt, no
// buffers, every wait bounded so a missing or stuck chip returns an error.
#ifndef TWI_MASTER_H
#define TWI_MASTER_H

#include <stdbool.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

// 400 kHz SCL, internal pull-ups on SDA/SCL (as Wire; the stick has its own).
void twim_init(void);
// START (a repeated START if no STOP since the last one), then SLA+R/W for
// the 7-bit addr; false on a NACK (no such chip), a bus error or a timeout.
bool twim_start(uint8_t addr, bool read);
// n bytes to the addressed chip; false unless each one was acknowledged.
bool twim_write(const uint8_t *buf, uint8_t n);
// n >= 1 bytes from the addressed chip: ACK after each, NACK after the last.
bool twim_read(uint8_t *buf, uint8_t n);
// STOP; if it cannot go out (bus held) the TWI is reset instead.
void twim_stop(void);

#ifdef __cplusplus
}
#endif

#endif
