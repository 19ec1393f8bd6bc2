/* TinyMPC generated code (tools/peers/gen_peers.py) on the MPC in TinyMPC's form
 * (mpc_qp.MpcQP.tiny): state [x_c, y, L_c prev, u_a prev] with y = c^T s, input the
 * change dv, N = P + 1 knots, the capture bound a box on y at the last knot and the input
 * bounds boxes on the "prev" states of knots 1..N-1. Per tick: x_0 and the L_c bounds
 * are set, then its ADMM solve runs, warm-started from its own slacks and duals. */
#include "tinympc/tiny_data.hpp"
#include "tinympc/admm.hpp"
#include "peer.h"
#include "peer_mpc_const.h"

extern "C" {
const char peer_name[] = "tinympc";

int peer_mpc_init(int mode) {
    (void)mode;
    return tiny_solver.work->N == PEER_P + 1 ? 0 : -1;
}

void peer_mpc_reset(void) {
    TinyWorkspace *w = tiny_solver.work;
    w->x.setZero(); w->u.setZero(); w->v.setZero(); w->vnew.setZero();
    w->z.setZero(); w->znew.setZero(); w->g.setZero(); w->y.setZero();
    w->q.setZero(); w->r.setZero(); w->p.setZero(); w->d.setZero();
}

int peer_mpc_solve(const peer_tick_t *t, preal *V, int *iters) {
    TinyWorkspace *w = tiny_solver.work;
    const int N = PEER_P + 1;
    int k, st;
    w->x(0, 0) = (tinytype)t->s0[0];
    w->x(1, 0) = (tinytype)((preal)PEER_K(TY) * t->s0[0] + t->s0[1]);
    w->x(2, 0) = (tinytype)t->vp[0];
    w->x(3, 0) = (tinytype)t->vp[1];
    for (k = 1; k < N; k++) {
        w->x_min(2, k) = (tinytype)-t->vmax_lc;
        w->x_max(2, k) = (tinytype)t->vmax_lc;
    }
    st = solve(&tiny_solver);
    for (k = 0; k < PEER_P; k++) {
        V[2 * k] = (preal)w->vnew(2, k + 1);
        V[2 * k + 1] = (preal)w->vnew(3, k + 1);
    }
    *iters = tiny_solver.solution->iter;
    return st;
}
}
