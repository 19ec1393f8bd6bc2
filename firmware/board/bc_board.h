/* Board layer for Cortex-M images (QEMU mps2-an386 / mps2-an500, STM32F405 netduinoplus2):
 * start-up, exit, fault reporting and stack painting. Not used by the core. */
#ifndef BC_BOARD_H
#define BC_BOARD_H
#include <stdint.h>

/* Exit codes that no test returns: 0xF0 + exception number (1..15), 0xF0 for an
 * unexpected interrupt, 0xEF for a stack overflow found at exit. */
#define BC_BOARD_EXIT_FAULT_BASE 0xF0
#define BC_BOARD_EXIT_HARDFAULT  (BC_BOARD_EXIT_FAULT_BASE + 3)   /* 243 */
#define BC_BOARD_EXIT_STACK_OVF  0xEF                             /* 239 */

#define BC_BOARD_STACK_PAINT 0xC5AC5AC5u  /* pattern word of unused stack */

/* Ends the program with `code` as the host's exit status. The default (weak) version
 * exits through semihosting; images with newlib stdio override it to flush first. */
void bc_board_exit(int code) __attribute__((noreturn));
/* Called once before main; the default (weak) is empty; newlib images open stdio here. */
void bc_board_libc_init(void);

/* Paints the unused stack (from the stack bottom up to the caller's stack pointer)
 * with BC_BOARD_STACK_PAINT. Start-up calls it once; call again to measure a region. */
void bc_board_stack_paint(void);
/* Peak stack depth in bytes since the last paint: stack top minus the lowest word that
 * no longer holds the pattern. */
uint32_t bc_board_stack_peak(void);
/* Current stack depth in bytes (stack top minus SP). */
uint32_t bc_board_stack_depth(void);
/* Size of the stack region reserved by the linker script, in bytes. */
uint32_t bc_board_stack_size(void);
/* 1 if the lowest stack word was overwritten (the stack is likely to have overflowed). */
int bc_board_stack_overflowed(void);
#endif
