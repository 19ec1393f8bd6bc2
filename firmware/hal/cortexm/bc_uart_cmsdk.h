/* CMSDK APB UART, polled (ARM MPS2 images; QEMU mps2-an386 connects UART0 to -serial).
 * Registers (PLATFORM: measured on QEMU 7.2): DATA +0x0, STATE +0x4 (bit 0 TX full,
 * bit 1 RX full), CTRL +0x8 (bit 0 TX enable, bit 1 RX enable), BAUDDIV +0x10 (>= 16;
 * QEMU does not pace the bytes). Only board code uses this, never the core. */
#ifndef BC_UART_CMSDK_H
#define BC_UART_CMSDK_H
#include <stdint.h>

#define BC_UART0_BASE 0x40004000u

/* Enables TX and RX with the given baud divisor (core clock / baud). */
void bc_uart_init(uint32_t base, uint32_t bauddiv);
/* Next received byte (0..255), or -1 when the receive buffer is empty. Never blocks. */
int bc_uart_getc(uint32_t base);
/* Writes one byte, waiting while the transmit buffer is full. */
void bc_uart_putc(uint32_t base, uint8_t c);
void bc_uart_write(uint32_t base, const char *s, int n);
#endif
