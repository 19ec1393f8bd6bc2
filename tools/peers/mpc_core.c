/* Our MPC (firmware/core/bc_mpc.c) behind the peer interface: the barrier problem,
 * Newton/Riccati, warm-started from its own shifted plan, with the firmware's caps. */
#include "peer.h"
#include "bc_ctrl.h"

const char peer_name[] = "core";
static bc_mpc_cfg_t cfg;
static bc_mpc_prob_t prob;
static bc_mpc_ws_t ws;
static int g_mode, g_iters_tick;
static real_t g_frac;  /* warm-start shift per call (windows) */

int peer_mpc_init(int mode) {
    bc_ctrl_cfg_t cc;
    bc_ctrl_cfg_default(&cc);
    cfg = cc.mpc;
    cfg.horizon = PEER_P;
    if (bc_mpc_setup(&cfg, bc_model_total_mass(&cc.model), cc.model.g, BC_R(0.9), &prob) != BC_OK)
        return -1;
    g_mode = mode;
    g_iters_tick = cc.mpc_iters_tick;
    g_frac = mode == PEER_MODE_TICK
        ? (real_t)cc.mpc_period_ticks * (real_t)cc.tick_us / (cfg.dt * BC_R(1e6)) : BC_R(1.0);
    ws.valid = 0;
    return 0;
}

void peer_mpc_reset(void) { ws.valid = 0; }

int peer_mpc_solve(const peer_tick_t *t, preal *V, int *iters) {
    bc_mpc_result_t r;
    int warm = ws.valid, k, cap;
    prob.vmax[0] = t->vmax_lc;
    if (warm) bc_mpc_shift(&prob, &ws, g_frac);
    cap = g_mode == PEER_MODE_TICK ? g_iters_tick : (warm ? cfg.max_iter : cfg.max_iter_cold);
    bc_mpc_solve(&cfg, &prob, &ws, t->s0, t->vp, warm, cap, &r);
    for (k = 0; k < PEER_P; k++) { V[2 * k] = ws.v[k][0]; V[2 * k + 1] = ws.v[k][1]; }
    *iters = r.iters;
    return r.code == BC_MPC_DIVERGED ? -2 : 0;
}
