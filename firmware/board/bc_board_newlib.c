/* Glue for images that use newlib stdio over semihosting (rdimon): opens the console,
 * bounds the heap below the reserved stack, reports the measured stack peak and exits
 * through exit() so that stdio is flushed. Not linked into the no-heap image. */
#include <stdio.h>
#include <stdlib.h>
#include <stdint.h>
#include <errno.h>
#include "bc_board.h"

extern char end[], __heap_end[];  /* heap = [end, __heap_end), from the linker script */
void initialise_monitor_handles(void);
void *_sbrk(ptrdiff_t incr);

void bc_board_libc_init(void) {
    initialise_monitor_handles();
}

/* Replaces librdimon's weak _sbrk, which only checks against SP: the heap must stay out
 * of the painted stack region. */
void *_sbrk(ptrdiff_t incr) {
    static char *brk = end;
    char *prev = brk;
    if (incr > __heap_end - brk || incr < end - brk) {
        errno = ENOMEM;
        return (void *)-1;
    }
    brk += incr;
    return prev;
}

void bc_board_exit(int code) {
    int ovf = bc_board_stack_overflowed();
    printf("stack: peak %lu of %lu bytes%s\n", (unsigned long)bc_board_stack_peak(),
           (unsigned long)bc_board_stack_size(), ovf ? " -- STACK OVERFLOW" : "");
    exit(ovf ? BC_BOARD_EXIT_STACK_OVF : code);
}
