/* Small Cortex-M program for validating the instruction-count plugin against a
 * plugin-free count (-singlestep -d exec,nochain). Runs each marker region several
 * times with different amounts of work, nested like the controller's tick. No libc. */
#include <stdint.h>
#include "bc_marks.h"

#define SELFTEST_REPS 4

static volatile uint32_t sink;

static __attribute__((noinline)) void work(uint32_t n) {
    uint32_t i;
    for (i = 0; i < n; i++) {
        sink = sink * 1664525u + 1013904223u;
    }
}

static __attribute__((noinline)) float fwork(uint32_t n) {
    volatile float x = 1.0f;
    uint32_t i;
    for (i = 0; i < n; i++) {
        x = x * 0.999f + 0.5f;
    }
    return x;
}

int main(void) {
    uint32_t k;
    for (k = 0; k < SELFTEST_REPS; k++) {
        bc_mark_tick_begin();
        bc_mark_est_begin();
        work(5u + k);
        bc_mark_est_end();
        bc_mark_mpc_begin();
        work(100u * (k + 1u));
        (void)fwork(50u);
        bc_mark_mpc_end();
        bc_mark_idqp_begin();
        (void)fwork(10u + 3u * k);
        bc_mark_idqp_end();
        bc_mark_tick_end();
    }
    return 0;
}
