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

// I2C bus recovery (UM10204 3.1.16), for start-up and after a failed
// transfer: a slave left mid-read by a reset (the Uno's DTR when the port
// opens) holds SDA low and answers nothing until its byte is clocked out.
// Releases the TWI, clocks SCL as a GPIO (open drain, ~100 kHz) until SDA is
// high, at most 9 times, sends a STOP, then twim_init(). Every wait bounded
// (~0.2 ms in all). Returns true if both lines are high afterwards (the bus
// is free), false if SDA or SCL is still held (a dead chip or a short).
// Safe to call at any time between transfers; ~15 us on a free bus.
bool twi_recover(void);

#ifdef __cplusplus
}
#endif

#endif
