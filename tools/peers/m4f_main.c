/* Cortex-M4F image of one peer backend (peer.h), float32, for QEMU mps2-an386 under the
 * instruction-count plugin (tools/qemu_plugin): region "solve" spans each backend call.
 *
 * MPC images (-DPEER_P=..): the recorded ticks of m4f_ticks.h in order, warm starts
 * carried from tick to tick, forgotten at each run start. ID-QP images: the QPs of
 * m4f_qps.h. Output over semihosting, one line per solve: "T status iters x..." with
 * the solution (V, or the ID-QP's x) as float32 bit patterns in hex, and at the end
 * "S <stack bytes> <heap calls at start-up> <at init> <after the solves> <peak bytes>".
 * The stack is the solves' peak below main's frame (painted window). */
#include <stdint.h>
#include <stddef.h>
#include <string.h>
#include "peer.h"
#include "peer_heap.h"
#include "bc_board.h"
#include "bc_semihost.h"
#ifdef PEER_P
#include "m4f_ticks.h"
#define NOUT PEER_NV
#else
#include "m4f_qps.h"
#define NOUT 3
#endif

__attribute__((noipa)) void bc_mark_solve_begin(void) { __asm__ volatile(""); }
__attribute__((noipa)) void bc_mark_solve_end(void) { __asm__ volatile(""); }

/* C++ static constructors (TinyMPC's generated data): symbols of tools/peers/m4f.ld. */
typedef void (*peer_ctor_t)(void);
extern peer_ctor_t __peer_init_array_start[], __peer_init_array_end[];

/* newlib's malloc grows the heap through _sbrk: [end, __heap_end) of the linker script. */
extern char end[], __heap_end[];
void *_sbrk(ptrdiff_t incr);
void *_sbrk(ptrdiff_t incr) {
    static char *brk = end;
    char *old = brk;
    if (incr > __heap_end - brk || incr < end - brk) return (void *)-1;
    brk += incr;
    return old;
}

static char line[16 + 9 * (NOUT + 4)];

static char *put_hex(char *p, uint32_t v) {
    static const char hx[] = "0123456789abcdef";
    int i;
    *p++ = ' ';
    for (i = 7; i >= 0; i--) *p++ = hx[(v >> (4 * i)) & 15u];
    return p;
}

static char *put_dec(char *p, long v) {
    char t[24];
    int n = 0;
    unsigned long u = v < 0 ? 0ul - (unsigned long)v : (unsigned long)v;
    *p++ = ' ';
    if (v < 0) *p++ = '-';
    do { t[n++] = (char)('0' + u % 10u); u /= 10u; } while (u);
    while (n) *p++ = t[--n];
    return p;
}

static void emit(int st, int iters, const preal *x) {
    char *p = line;
    int i;
    *p++ = 'T';
    p = put_dec(p, st);
    p = put_dec(p, iters);
    for (i = 0; i < NOUT; i++) {
        uint32_t b;
        memcpy(&b, &x[i], sizeof b);
        p = put_hex(p, b);
    }
    *p++ = '\n';
    *p = 0;
    bc_semihost_write0(line);
}

int main(void) {
    static preal x[NOUT];
    unsigned long hc[3];
    size_t peak;
    uint32_t base, stack;
    peer_ctor_t *c;
    int k, it, st;
    for (c = __peer_init_array_start; c < __peer_init_array_end; c++) (*c)();
    peer_heap_mark(0);
#ifdef PEER_P
    if (peer_mpc_init(PEER_MODE_TICK) != 0) return 2;
#else
    if (peer_qp_init() != 0) return 2;
#endif
    peer_heap_mark(1);
    base = bc_board_stack_depth();
    bc_board_stack_paint();
    for (k = 0; k < PEER_M4F_N; k++) {
        it = 0;
#ifdef PEER_P
        {
            peer_tick_t t;
            t.s0[0] = peer_ticks[k][0]; t.s0[1] = peer_ticks[k][1];
            t.vp[0] = peer_ticks[k][2]; t.vp[1] = peer_ticks[k][3];
            t.vmax_lc = peer_ticks[k][4];
            if (peer_run_start[k]) peer_mpc_reset();
            bc_mark_solve_begin();
            st = peer_mpc_solve(&t, x, &it);
            bc_mark_solve_end();
        }
#else
        bc_mark_solve_begin();
        st = peer_qp_solve(&peer_qps[k], x, &it);
        bc_mark_solve_end();
#endif
        emit(st, it, x);
    }
    stack = bc_board_stack_peak() - base;
    peer_heap_mark(2);
    peer_heap_marks(hc, &peak);
    {
        char *p = line;
        *p++ = 'S';
        p = put_dec(p, (long)stack);
        p = put_dec(p, (long)hc[0]);
        p = put_dec(p, (long)hc[1]);
        p = put_dec(p, (long)hc[2]);
        p = put_dec(p, (long)peak);
        *p++ = '\n';
        *p = 0;
        bc_semihost_write0(line);
    }
    return 0;
}
