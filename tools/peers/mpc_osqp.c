/* OSQP 1.x generated code (vectors as parameters) on the sparse MPC QP of mpc_qp.py:
 * x = [v_0 .. v_{P-1}, s_1 .. s_P]; rows: 2P dynamics, 2P input boxes, 1 capture.
 * Per tick: q (from v_prev), l/u (A_d s0 and the L_c bound) are updated, then solved,
 * warm-started from its previous solution (OSQP's default). Compiled with
 * -DPEER_OSQP_WS="<prefix>workspace.h" -DPEER_OSQP_SOLVER=<prefix>solver. */
#include "peer.h"
#include "osqp.h"
#include PEER_OSQP_WS
#include "peer_mpc_const.h"

const char peer_name[] = "osqp";
#define NX (4 * PEER_P)
#define NC (4 * PEER_P + 1)
static OSQPFloat q[NX], l[NC], u[NC], x0[NX], y0[NC];
static const double AD[4] = PEER_K(AD);
static const double WD[2] = PEER_WD;

int peer_mpc_init(int mode) {
    int k;
    (void)mode;
    for (k = 0; k < NC; k++) l[k] = u[k] = 0;
    for (k = 0; k < PEER_P; k++) {
        l[2 * PEER_P + 2 * k] = (OSQPFloat)-PEER_K(VMAX_LC);
        u[2 * PEER_P + 2 * k] = (OSQPFloat)PEER_K(VMAX_LC);
        l[2 * PEER_P + 2 * k + 1] = (OSQPFloat)-PEER_K(VMAX_UA);
        u[2 * PEER_P + 2 * k + 1] = (OSQPFloat)PEER_K(VMAX_UA);
    }
    l[NC - 1] = (OSQPFloat)-PEER_K(ZETA);
    u[NC - 1] = (OSQPFloat)PEER_K(ZETA);
    return 0;
}

void peer_mpc_reset(void) { osqp_warm_start(&PEER_OSQP_SOLVER, x0, y0); }

int peer_mpc_solve(const peer_tick_t *t, preal *V, int *iters) {
    OSQPSolver *s = &PEER_OSQP_SOLVER;
    int k;
    q[0] = (OSQPFloat)(-2 * WD[0]) * t->vp[0];
    q[1] = (OSQPFloat)(-2 * WD[1]) * t->vp[1];
    l[0] = u[0] = (OSQPFloat)AD[0] * t->s0[0] + (OSQPFloat)AD[1] * t->s0[1];
    l[1] = u[1] = (OSQPFloat)AD[2] * t->s0[0] + (OSQPFloat)AD[3] * t->s0[1];
    for (k = 0; k < PEER_P; k++) {
        l[2 * PEER_P + 2 * k] = -t->vmax_lc;
        u[2 * PEER_P + 2 * k] = t->vmax_lc;
    }
    if (osqp_update_data_vec(s, q, l, u) != 0) return -11;
    osqp_solve(s);
    for (k = 0; k < PEER_NV; k++) V[k] = s->solution->x[k];
    *iters = (int)s->info->iter;
    return s->info->status_val == OSQP_SOLVED ? 0 : (int)s->info->status_val;
}
