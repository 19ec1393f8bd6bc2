/* SLCAN framing (see bc_slcan.h). */
#include "bc_slcan.h"

static int hexval(char c) {
    if (c >= '0' && c <= '9') return c - '0';
    if (c >= 'A' && c <= 'F') return c - 'A' + 10;
    if (c >= 'a' && c <= 'f') return c - 'a' + 10;
    return -1;
}

void bc_slcan_rx_init(bc_slcan_rx_t *rx) {
    rx->n = 0;
    rx->overflow = 0;
}

/* "tIIIL<2L hex>": 5 + 2 L characters. */
static int parse_frame(const char *s, int n, bc_can_frame_t *f) {
    int i, dlc;
    uint32_t id = 0u;
    if (n < 5) return 0;
    for (i = 1; i <= 3; i++) {
        int h = hexval(s[i]);
        if (h < 0) return 0;
        id = (id << 4) | (uint32_t)h;
    }
    dlc = s[4] - '0';
    if (id > 0x7FFu || dlc < 0 || dlc > 8 || n != 5 + 2 * dlc) return 0;
    f->id = id;
    f->dlc = (uint8_t)dlc;
    for (i = 0; i < 8; i++) f->data[i] = 0u;
    for (i = 0; i < dlc; i++) {
        int hi = hexval(s[5 + 2 * i]), lo = hexval(s[6 + 2 * i]);
        if (hi < 0 || lo < 0) return 0;
        f->data[i] = (uint8_t)(hi << 4 | lo);
    }
    return 1;
}

int bc_slcan_feed(bc_slcan_rx_t *rx, uint8_t byte, bc_can_frame_t *f, char *cmd) {
    int n, r;
    if (byte != '\r' && byte != '\n') {
        if (rx->n < BC_SLCAN_LINE_MAX) rx->line[rx->n++] = (char)byte;
        else rx->overflow = 1;
        return BC_SLCAN_NONE;
    }
    n = rx->n;
    r = rx->overflow ? BC_SLCAN_BAD : BC_SLCAN_NONE;
    rx->n = 0;
    rx->overflow = 0;
    if (r == BC_SLCAN_BAD || n == 0) return r;
    if (rx->line[0] == 't') return parse_frame(rx->line, n, f) ? BC_SLCAN_FRAME : BC_SLCAN_BAD;
    if ((rx->line[0] >= 'A' && rx->line[0] <= 'Z') || (rx->line[0] >= 'a' && rx->line[0] <= 'z')) {
        if (rx->line[0] == 'T' || rx->line[0] == 'r' || rx->line[0] == 'R'
            || rx->line[0] == 'd' || rx->line[0] == 'D' || rx->line[0] == 'b'
            || rx->line[0] == 'B')
            return BC_SLCAN_BAD;  /* frame kinds this bus does not carry */
        *cmd = rx->line[0];
        return BC_SLCAN_CMD;
    }
    return BC_SLCAN_BAD;
}

int bc_slcan_format(const bc_can_frame_t *f, char *buf) {
    static const char hex[] = "0123456789ABCDEF";
    int i, n = 0;
    if (f->id > 0x7FFu || f->dlc > 8u) return -1;
    buf[n++] = 't';
    buf[n++] = hex[(f->id >> 8) & 0xFu];
    buf[n++] = hex[(f->id >> 4) & 0xFu];
    buf[n++] = hex[f->id & 0xFu];
    buf[n++] = (char)('0' + f->dlc);
    for (i = 0; i < f->dlc; i++) {
        buf[n++] = hex[f->data[i] >> 4];
        buf[n++] = hex[f->data[i] & 0xFu];
    }
    buf[n++] = '\r';
    return n;
}
