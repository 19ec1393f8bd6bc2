/* Stack painting: measured peak stack use, as a check of the -fstack-usage estimate. */
#include "bc_board.h"

extern uint32_t __stack_top[], __stack_bottom[];

static uintptr_t bc_sp(void) {
    uintptr_t sp;
    __asm__ volatile("mov %0, sp" : "=r"(sp));
    return sp;
}

/* noinline: it paints below its own frame, which must be the deepest live one. */
__attribute__((noinline)) void bc_board_stack_paint(void) {
    volatile uint32_t *p = __stack_bottom;
    volatile uint32_t *end = (volatile uint32_t *)(bc_sp() & ~(uintptr_t)3u);
    while (p < end) {
        *p++ = BC_BOARD_STACK_PAINT;
    }
}

uint32_t bc_board_stack_peak(void) {
    const volatile uint32_t *p = __stack_bottom;
    while (p < __stack_top && *p == BC_BOARD_STACK_PAINT) {
        p++;
    }
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)p);
}

uint32_t bc_board_stack_depth(void) {
    return (uint32_t)((uintptr_t)__stack_top - bc_sp());
}

uint32_t bc_board_stack_size(void) {
    return (uint32_t)((uintptr_t)__stack_top - (uintptr_t)__stack_bottom);
}

int bc_board_stack_overflowed(void) {
    return *(const volatile uint32_t *)__stack_bottom != BC_BOARD_STACK_PAINT;
}
