/* CMSDK APB UART, polled (see bc_uart_cmsdk.h). */
#include "bc_uart_cmsdk.h"

#define REG(base, off) (*(volatile uint32_t *)((base) + (off)))
#define UART_DATA    0x00u
#define UART_STATE   0x04u
#define UART_CTRL    0x08u
#define UART_BAUDDIV 0x10u
#define STATE_TX_FULL 0x1u
#define STATE_RX_FULL 0x2u
#define CTRL_TX_EN   0x1u
#define CTRL_RX_EN   0x2u

void bc_uart_init(uint32_t base, uint32_t bauddiv) {
    REG(base, UART_BAUDDIV) = bauddiv < 16u ? 16u : bauddiv;
    REG(base, UART_CTRL) = CTRL_TX_EN | CTRL_RX_EN;
}

int bc_uart_getc(uint32_t base) {
    if (!(REG(base, UART_STATE) & STATE_RX_FULL)) return -1;
    return (int)(REG(base, UART_DATA) & 0xFFu);
}

void bc_uart_putc(uint32_t base, uint8_t c) {
    while (REG(base, UART_STATE) & STATE_TX_FULL) {
    }
    REG(base, UART_DATA) = c;
}

void bc_uart_write(uint32_t base, const char *s, int n) {
    int i;
    for (i = 0; i < n; i++) bc_uart_putc(base, (uint8_t)s[i]);
}
