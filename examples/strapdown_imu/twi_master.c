// Polling TWI master (ATmega328P datasheet ch. 22). Replaces the Arduino Wire
// library, whose ISR, state machine and 32-byte buffers cost ~2 KB of flash
// that three register-burst drivers do not need.
#include "twi_master.h"

#include <avr/io.h>
#include <util/twi.h>

#define SCL_HZ 400000UL
// A waiting iteration takes ~12 cycles: 1500 are ~1.1 ms, >40 byte times at
// 400 kHz, so only a stuck bus (a chip holding SDA/SCL) runs out.
#define WAIT_LOOPS 1500u
#define GO (_BV(TWINT) | _BV(TWEN)) // writing TWINT = 1 starts the next step
#define TIMED_OUT 0xFF              // not a TWSR status (low 3 bits masked)

// Starts one bus step and waits for it: the TWSR status, or TIMED_OUT.
// The step is over when TWINT is set and TWSR shows `expect` or anything
// new. On the chip TWINT alone would do (the TWCR write clears it); simavr
// 1.6, the HIL harness, never clears a polled TWINT and only updates TWSR
// when the step ends (its data moves at once, so a stale "same status as
// before" is harmless there). Polling, not the TWI interrupt: a second TWI
// ISR would clash with Wire's wherever Wire is still linked.
static uint8_t step(uint8_t twcr, uint8_t expect)
{
    uint8_t was = TW_STATUS;
    TWCR = twcr;
    for (uint16_t i = WAIT_LOOPS; i; i--) {
        uint8_t st = TW_STATUS;
        if ((TWCR & _BV(TWINT)) && (st == expect || st != was))
            return st;
    }
    return TIMED_OUT;
}

void twim_init(void)
{
    PORTC |= _BV(PORTC4) | _BV(PORTC5); // SDA, SCL
    TWSR = 0;                           // prescaler 1
    TWBR = (uint8_t)((F_CPU / SCL_HZ - 16) / 2);
    TWCR = _BV(TWEN);
}

bool twim_start(uint8_t addr, bool read)
{
    uint8_t st = step(GO | _BV(TWSTA), TW_START);
    if (st != TW_START && st != TW_REP_START)
        return false;
    TWDR = (uint8_t)(addr << 1 | read);
    if (read)
        return step(GO, TW_MR_SLA_ACK) == TW_MR_SLA_ACK;
    // simavr 1.6 reports an acknowledged SLA+W as 0x28 (data ACK); on the
    // chip 0x28 cannot follow an address, so accepting it costs nothing
    st = step(GO, TW_MT_SLA_ACK);
    return st == TW_MT_SLA_ACK || st == TW_MT_DATA_ACK;
}

bool twim_write(const uint8_t *buf, uint8_t n)
{
    while (n--) {
        TWDR = *buf++;
        if (step(GO, TW_MT_DATA_ACK) != TW_MT_DATA_ACK)
            return false;
    }
    return true;
}

bool twim_read(uint8_t *buf, uint8_t n)
{
    while (n--) {
        // ACK asks for another byte; NACK on the last ends the chip's burst
        if (n ? step(GO | _BV(TWEA), TW_MR_DATA_ACK) != TW_MR_DATA_ACK
              : step(GO, TW_MR_DATA_NACK) != TW_MR_DATA_NACK)
            return false;
        *buf++ = TWDR;
    }
    return true;
}

void twim_stop(void)
{
    TWCR = GO | _BV(TWSTO);
    for (uint16_t i = WAIT_LOOPS; i; i--)
        if (!(TWCR & _BV(TWSTO))) // the hardware clears it once STOP is out
            return;
    TWCR = 0; // back to idle; the next START's TWEN re-enables the TWI
}

// ---- bus recovery --------------------------------------------------------

#include <util/delay.h>

#define SDA_BIT _BV(PORTC4)
#define SCL_BIT _BV(PORTC5)
// open drain by the direction bit: output (PORT bit 0) = low, input = released
// (the stick's pull-ups, and ours, pull it high)
static void line(uint8_t bit, bool high)
{
    PORTC &= (uint8_t)~bit;
    if (high)
        DDRC &= (uint8_t)~bit;
    else
        DDRC |= bit;
}

// released SCL rises unless a slave stretches the clock: wait for it, bounded
static bool scl_high(void)
{
    for (uint8_t i = 0; i < 50; i++) { // <= 50 us
        if (PINC & SCL_BIT)
            return true;
        _delay_us(1);
    }
    return false;
}

bool twi_recover(void)
{
    TWCR = 0; // the TWI lets go of the pins; they are GPIO again
    line(SDA_BIT, true);
    line(SCL_BIT, true);
    _delay_us(5);
    for (uint8_t i = 0; i < 9 && !(PINC & SDA_BIT); i++) {
        line(SCL_BIT, false);
        _delay_us(5);
        line(SCL_BIT, true);
        scl_high();
        _delay_us(5);
    }
    // STOP: SDA low -> high while SCL is high
    line(SCL_BIT, false);
    _delay_us(5);
    line(SDA_BIT, false);
    _delay_us(5);
    line(SCL_BIT, true);
    scl_high();
    _delay_us(5);
    line(SDA_BIT, true);
    _delay_us(5);
    bool free = (PINC & SDA_BIT) && (PINC & SCL_BIT);
    twim_init();
    return free;
}
