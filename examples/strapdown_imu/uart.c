/* USART0 driver: the Arduino core's HardwareSerial rules (ATmega328P
 * datasheet, section 19 USART0), two rings indexed by power-of-two masks. */
#include "uart.h"

#include <avr/interrupt.h>
#include <avr/io.h>
#include <util/atomic.h>

#if (UART_RX_SIZE & (UART_RX_SIZE - 1)) || (UART_TX_SIZE & (UART_TX_SIZE - 1)) ||                  \
    UART_RX_SIZE > 256 || UART_TX_SIZE > 256
#error "ring sizes must be powers of two up to 256"
#endif

static uint8_t rx_buf[UART_RX_SIZE], tx_buf[UART_TX_SIZE];
/* rx: head by the interrupt, tail by the loop; tx: the other way round */
static volatile uint8_t rx_head, rx_tail, tx_head, tx_tail;
static uint8_t written; /* uart_flush waits only after a first byte */

ISR(USART_RX_vect)
{
    uint8_t err = UCSR0A & _BV(UPE0), c = UDR0; /* UPE0 is valid before UDR0 is read */
    uint8_t h = (uint8_t)((rx_head + 1) & (UART_RX_SIZE - 1));
    if (!err && h != rx_tail) { /* a full ring drops the new byte */
        rx_buf[rx_head] = c;
        rx_head = h;
    }
}

/* next queued byte into UDR0 (UDR0 empty, ring not empty); TXC0 is cleared
 * by writing a one, so a flush sees the end of this byte */
static void tx_next(void)
{
    uint8_t t = tx_tail;
    UDR0 = tx_buf[t];
    UCSR0A = (uint8_t)((UCSR0A & (_BV(U2X0) | _BV(MPCM0))) | _BV(TXC0));
    t = (uint8_t)((t + 1) & (UART_TX_SIZE - 1));
    tx_tail = t;
    if (t == tx_head)
        UCSR0B &= (uint8_t)~_BV(UDRIE0);
}

ISR(USART_UDRE_vect)
{
    tx_next();
}

void uart_begin(uint32_t baud)
{
    uint16_t ubrr = (uint16_t)((F_CPU / 4 / baud - 1) / 2); /* U2X0: 16 at 115200 (+2.1 %) */
    UCSR0A = _BV(U2X0);
    UBRR0H = (uint8_t)(ubrr >> 8);
    UBRR0L = (uint8_t)ubrr;
    UCSR0C = _BV(UCSZ01) | _BV(UCSZ00); /* 8N1 */
    UCSR0B = _BV(RXEN0) | _BV(TXEN0) | _BV(RXCIE0);
}

static void put(uint8_t c)
{
    uint8_t h;
    written = 1;
    if (tx_head == tx_tail && (UCSR0A & _BV(UDRE0))) {
        /* idle: straight into the data register */
        ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
        {
            UDR0 = c;
            UCSR0A = (uint8_t)((UCSR0A & (_BV(U2X0) | _BV(MPCM0))) | _BV(TXC0));
        }
        return;
    }
    h = (uint8_t)((tx_head + 1) & (UART_TX_SIZE - 1));
    while (h == tx_tail)
        if (!(SREG & _BV(SREG_I)) && (UCSR0A & _BV(UDRE0)))
            tx_next(); /* interrupts off: drain by polling */
    tx_buf[tx_head] = c;
    ATOMIC_BLOCK(ATOMIC_RESTORESTATE)
    {
        tx_head = h;
        UCSR0B |= _BV(UDRIE0);
    }
}

void uart_write(const uint8_t *p, uint8_t n)
{
    while (n--)
        put(*p++);
}

uint8_t uart_tx_room(void)
{
    return (uint8_t)((tx_tail - tx_head - 1) & (UART_TX_SIZE - 1));
}

uint8_t uart_available(void)
{
    return (uint8_t)((rx_head - rx_tail) & (UART_RX_SIZE - 1));
}

int uart_read(void)
{
    uint8_t t = rx_tail, c;
    if (t == rx_head)
        return -1;
    c = rx_buf[t];
    rx_tail = (uint8_t)((t + 1) & (UART_RX_SIZE - 1));
    return c;
}

void uart_flush(void)
{
    if (!written)
        return;
    while ((UCSR0B & _BV(UDRIE0)) || !(UCSR0A & _BV(TXC0)))
        if (!(SREG & _BV(SREG_I)) && (UCSR0B & _BV(UDRIE0)) && (UCSR0A & _BV(UDRE0)))
            tx_next();
}
