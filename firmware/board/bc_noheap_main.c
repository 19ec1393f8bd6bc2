/* Main of the no-heap proof image (make check-noheap). The image is linked with every
 * newlib allocator symbol wrapped and no wrapper defined, and with the whole core
 * archive, so any reference to an allocator anywhere in the core or in the libc/libm
 * code it pulls in is a link error. No stdio here: newlib's printf allocates.
 * Once firmware/core/bc_ctrl.c exists the Makefile defines BC_NOHEAP_CTRL and this runs
 * the controller on a constant nominal input and reports the stack peak of one tick. */
#include "bc_types.h"
#include "bc_board.h"
#include "bc_semihost.h"

#ifndef BC_NOHEAP_CTRL
#define BC_NOHEAP_CTRL 0
#endif

#if BC_NOHEAP_CTRL
#include "bc_ctrl.h"

#define BC_NOHEAP_TICKS 50

static bc_ctrl_cfg_t cfg;
static bc_ctrl_t ctrl;
static bc_input_t in;
static bc_output_t out;

static int run_ctrl(void) {
    static const real_t q0[BC_NQ] = { BC_R(0.9381), BC_R(1.3832), BC_R(-0.7505) };
    uint32_t depth, peak = 0u;
    int i, j;
    bc_ctrl_cfg_default(&cfg);
    if (bc_ctrl_init(&ctrl, &cfg) != BC_OK) {
        return 2;
    }
    for (j = 0; j < BC_NQ; j++) {
        in.q[j] = q0[j];
        in.qd[j] = BC_R(0.0);
    }
    in.h_ref = BC_R(0.9);
    in.th_ref = BC_R(1.5707963);
    in.enable = 1;
    for (i = 0; i < BC_NOHEAP_TICKS; i++) {
        uint32_t p;
        in.seq = (uint32_t)i + 1u;
        in.t_us = (uint32_t)i * 1000u;
        bc_board_stack_paint();
        depth = bc_board_stack_depth();
        bc_ctrl_step(&ctrl, &in, &out);
        p = bc_board_stack_peak() - depth;
        peak = p > peak ? p : peak;
        for (j = 0; j < BC_NQ; j++) {
            if (!bc_isfinite(out.tau[j])) {
                return 3;
            }
        }
    }
    bc_semihost_write0("noheap image: bc_ctrl_step stack peak ");
    bc_semihost_write_dec(peak);
    bc_semihost_write0(" bytes (from the caller's SP), mode ");
    bc_semihost_write_dec((uint32_t)out.mode);
    bc_semihost_write0(", sizeof(bc_ctrl_t) ");
    bc_semihost_write_dec((uint32_t)sizeof ctrl);
    bc_semihost_write0(" bytes\n");
    return 0;
}
#endif

int main(void) {
    int rc = 0;
    volatile int err = BC_ERR_ARG;
    if (bc_err_str(err)[0] == '\0') {
        rc = 1;
    }
#if BC_NOHEAP_CTRL
    if (rc == 0) {
        rc = run_ctrl();
    }
#endif
    bc_semihost_write0("noheap image: total stack peak ");
    bc_semihost_write_dec(bc_board_stack_peak());
    bc_semihost_write0(" bytes\n");
    return rc;
}
