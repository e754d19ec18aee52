/* Interrupt-driven USART0 (115200 8N1 on the Uno's USB serial), in place of
 * the Arduino core's HardwareSerial: the same buffering and blocking rules
 * in a third of its flash (no Print/Stream classes, no virtual calls).
 * Receive ring UART_RX_SIZE bytes (a whole CALIB frame fits while the loop
 * runs a filter step), transmit ring UART_TX_SIZE bytes. */
#ifndef FW_UART_H
#define FW_UART_H

#include <stdint.h>

#define UART_RX_SIZE 128
#define UART_TX_SIZE 64

#ifdef __cplusplus
extern "C" {
#endif

/* 8N1 at baud, double speed (U2X0) as the Arduino core sets it */
void uart_begin(uint32_t baud);
/* queues n bytes, waiting while the transmit ring is full */
void uart_write(const uint8_t *p, uint8_t n);
/* bytes that can be queued without waiting */
uint8_t uart_tx_room(void);
/* received bytes waiting; uart_read returns the next one (-1: none) */
uint8_t uart_available(void);
int uart_read(void);
/* waits until every queued byte has left the shift register */
void uart_flush(void);

#ifdef __cplusplus
}
#endif
#endif
