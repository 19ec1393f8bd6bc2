/* ARM semihosting calls. QEMU needs -semihosting-config enable=on,target=native. */
#include "bc_semihost.h"

uint32_t bc_semihost_call(uint32_t op, const void *arg) {
    register uint32_t r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void bc_semihost_write0(const char *s) {
    (void)bc_semihost_call(BC_SH_SYS_WRITE0, s);
}

void bc_semihost_write_hex(uint32_t v) {
    char buf[11];
    int i;
    buf[0] = '0';
    buf[1] = 'x';
    for (i = 0; i < 8; i++) {
        uint32_t d = (v >> (28 - 4 * i)) & 0xFu;
        buf[2 + i] = (char)(d < 10u ? '0' + d : 'a' + (d - 10u));
    }
    buf[10] = '\0';
    bc_semihost_write0(buf);
}

void bc_semihost_write_dec(uint32_t v) {
    char buf[11];
    int i = 10;
    buf[10] = '\0';
    do {
        buf[--i] = (char)('0' + v % 10u);
        v /= 10u;
    } while (v != 0u && i > 0);
    bc_semihost_write0(&buf[i]);
}

void bc_semihost_exit(int code) {
    /* SYS_EXIT_EXTENDED takes {reason, status}; QEMU exits with `status`. */
    const uint32_t block[2] = { BC_SH_ADP_APP_EXIT, (uint32_t)code };
    (void)bc_semihost_call(BC_SH_SYS_EXIT_EXTENDED, block);
    /* Fallback for hosts without the extension: plain SYS_EXIT (status 0 or 1). */
    (void)bc_semihost_call(BC_SH_SYS_EXIT, (const void *)(uintptr_t)
                           (code == 0 ? BC_SH_ADP_APP_EXIT : 0x20023u /* RunTimeError */));
    for (;;) {
        __asm__ volatile("bkpt 0x00");
    }
}
