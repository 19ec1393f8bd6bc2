/* ARM semihosting (bkpt 0xAB) for Cortex-M under QEMU or a debugger: console output and
 * exit with a status code. Only used by board code and test images, never by the core. */
#ifndef BC_SEMIHOST_H
#define BC_SEMIHOST_H
#include <stdint.h>

#define BC_SH_SYS_WRITE0        0x04u
#define BC_SH_SYS_EXIT          0x18u
#define BC_SH_SYS_EXIT_EXTENDED 0x20u
#define BC_SH_ADP_APP_EXIT      0x20026u  /* ADP_Stopped_ApplicationExit */

/* Raw call: op in r0, parameter in r1, result in r0. */
uint32_t bc_semihost_call(uint32_t op, const void *arg);
/* Writes a NUL-terminated string to the host console (no libc needed). */
void bc_semihost_write0(const char *s);
/* Writes "0x" and 8 hex digits. */
void bc_semihost_write_hex(uint32_t v);
/* Writes an unsigned decimal number. */
void bc_semihost_write_dec(uint32_t v);
/* Ends the program; the host (QEMU) exits with `code` (SYS_EXIT_EXTENDED). */
void bc_semihost_exit(int code) __attribute__((noreturn));
#endif
