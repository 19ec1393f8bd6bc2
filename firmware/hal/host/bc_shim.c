/* Flat C entry points for the Python binding (sim_bridge/core.py, ctypes). Host only:
 * converts doubles to the build's real_t and back, so one binding serves both builds.
 * Memory for the controller comes from the caller (bc_shim_sizeof). */
#include <stddef.h>
#include <string.h>
#include "bc_ctrl.h"

typedef struct { bc_ctrl_cfg_t cfg; bc_ctrl_t ctrl; } bc_shim_t;

int bc_shim_sizeof(void) { return (int)sizeof(bc_shim_t); }
int bc_shim_real_is_float(void) { return BC_REAL_IS_FLOAT; }
int bc_shim_p_max(void) { return BC_P_MAX; }

/* The COM-height references the core accepts (m): bc_ctrl_cfg_default's range, outside
 * which a sample is rejected as out of range. The bench validates scenarios with it. */
void bc_shim_h_ref_limits(double *lo, double *hi) {
    bc_ctrl_cfg_t c;
    bc_ctrl_cfg_default(&c);
    *lo = (double)c.h_ref_min;
    *hi = (double)c.h_ref_max;
}

/* Settings: solver (0 newton, 1 ngd), horizon, mpc_period_ticks, mpc_iters_tick,
 * cp_form (0 dcm, 1 seed), disc (0 zoh, 1 euler). Returns a bc_err_t. */
int bc_shim_init(void *mem, int solver, int horizon, int period, int iters, int cp_form,
                 int disc) {
    bc_shim_t *s = (bc_shim_t *)mem;
    memset(s, 0, sizeof *s);
    bc_ctrl_cfg_default(&s->cfg);
    s->cfg.mpc.solver = solver ? BC_SOLVER_NGD : BC_SOLVER_NEWTON;
    s->cfg.mpc.horizon = horizon;
    s->cfg.mpc_period_ticks = period;
    if (iters > 0) s->cfg.mpc_iters_tick = iters;
    s->cfg.mpc.cp_form = cp_form ? BC_CP_SEED : BC_CP_DCM;
    s->cfg.mpc.disc = disc ? BC_DISC_EULER : BC_DISC_ZOH;
    return bc_ctrl_init(&s->ctrl, &s->cfg);
}

/* The setting that failed validation at the last init (bc_cfg_field_str), "none" if none. */
const char *bc_shim_cfg_error(void *mem) {
    return bc_cfg_field_str(((bc_shim_t *)mem)->ctrl.cfg_field);
}

/* Tuning hook for experiments: set a named gain, then re-init. Returns 0 if known. */
int bc_shim_set(void *mem, const char *name, double value) {
    bc_shim_t *s = (bc_shim_t *)mem;
    real_t v = (real_t)value;
    if (!strcmp(name, "lc_max")) s->cfg.mpc.lc_max = v;
    else if (!strcmp(name, "w_l")) s->cfg.idqp.w_l = v;
    else if (!strcmp(name, "w_ua")) s->cfg.idqp.w_ua = v;
    else if (!strcmp(name, "w_t")) s->cfg.idqp.w_t = v;
    else if (!strcmp(name, "w_h")) s->cfg.idqp.w_h = v;
    else if (!strcmp(name, "k_l")) s->cfg.idqp.k_l = v;
    else if (!strcmp(name, "kp_t")) s->cfg.idqp.kp_t = v;
    else if (!strcmp(name, "kd_t")) s->cfg.idqp.kd_t = v;
    else if (!strcmp(name, "kp_h")) s->cfg.idqp.kp_h = v;
    else if (!strcmp(name, "kd_h")) s->cfg.idqp.kd_h = v;
    else if (!strcmp(name, "w_du")) s->cfg.idqp.w_du = v;
    else if (!strcmp(name, "w_s0")) s->cfg.mpc.w_s[0] = v;
    else if (!strcmp(name, "w_s1")) s->cfg.mpc.w_s[1] = v;
    else if (!strcmp(name, "w_d0")) s->cfg.mpc.w_d[0] = v;
    else if (!strcmp(name, "w_cp")) s->cfg.mpc.w_cp = v;
    else if (!strcmp(name, "d_foot")) s->cfg.idqp.d_foot = v;
    else if (!strcmp(name, "mu")) s->cfg.idqp.mu = v;
    else if (!strcmp(name, "fz_min")) s->cfg.idqp.fz_min = v;
    else if (!strcmp(name, "ref_omega")) s->cfg.ref_omega = v;
    else if (!strcmp(name, "ref_th_omega")) s->cfg.ref_th_omega = v;
    else if (!strcmp(name, "ref_th_acc_max")) s->cfg.ref_th_acc_max = v;
    else if (!strcmp(name, "ref_acc_max")) s->cfg.ref_acc_max = v;
    else if (!strcmp(name, "fall_cp_max")) s->cfg.fall_cp_max = v;
    else if (!strcmp(name, "w_t_rec")) s->cfg.idqp.w_t_rec = v;
    else if (!strcmp(name, "w_l_rec")) s->cfg.idqp.w_l_rec = v;
    else if (!strcmp(name, "w_ua_rec")) s->cfg.idqp.w_ua_rec = v;
    else if (!strcmp(name, "ua_fz_rec")) s->cfg.idqp.ua_fz_rec = v;
    else if (!strcmp(name, "rec_dh_fwd")) s->cfg.rec_dh_fwd = v;
    else if (!strcmp(name, "rec_rise_v")) s->cfg.rec_rise_v = v;
    else if (!strcmp(name, "rec_cp_lo")) s->cfg.rec_cp_lo = v;
    else if (!strcmp(name, "rec_cp_hi")) s->cfg.rec_cp_hi = v;
    else if (!strcmp(name, "rec_lc_max_fwd")) s->cfg.rec_lc_max_fwd = v;
    else if (!strcmp(name, "rec_lc_max_back")) s->cfg.rec_lc_max_back = v;
    else if (!strcmp(name, "rec_dh_back")) s->cfg.rec_dh_back = v;
    else if (!strcmp(name, "rec_release_s")) s->cfg.rec_release_s = v;
    else if (!strcmp(name, "est_l_omega")) s->cfg.est_l_omega = v;
    else if (!strcmp(name, "est_w_omega")) s->cfg.est_w_omega = v;
    else if (!strcmp(name, "est_w_gate")) s->cfg.est_w_gate = v;
    else if (!strcmp(name, "est_w_gate_rec")) s->cfg.est_w_gate_rec = v;
    else if (!strcmp(name, "mass_unc0")) s->cfg.mass_unc0 = v;
    else if (!strcmp(name, "mass_unc_min")) s->cfg.mass_unc_min = v;
    else if (!strcmp(name, "est_z_omega")) s->cfg.est_z_omega = v;
    else if (!strcmp(name, "qd_lpf_hz")) s->cfg.qd_lpf_hz = v;
    else if (!strcmp(name, "est_k_rate")) s->cfg.est_k_rate = v;
    else if (!strcmp(name, "fz_noise")) s->cfg.fz_noise = v;
    else if (!strcmp(name, "torque_unc")) s->cfg.torque_unc = v;
    else if (!strcmp(name, "model_mass0")) s->cfg.model.mass[0] = v;
    else if (!strcmp(name, "model_len0")) s->cfg.model.len[0] = v;
    else if (!strcmp(name, "model_mass1")) s->cfg.model.mass[1] = v;
    else if (!strcmp(name, "model_len1")) s->cfg.model.len[1] = v;
    else if (!strcmp(name, "model_mass2")) s->cfg.model.mass[2] = v;
    else if (!strcmp(name, "model_len2")) s->cfg.model.len[2] = v;
    else if (!strcmp(name, "est_l_gate")) s->cfg.est_l_gate = v;
    else if (!strcmp(name, "est_l_hold")) s->cfg.est_l_hold = v;
    else if (!strcmp(name, "iters")) s->cfg.mpc_iters_tick = (int)value;
    else return -1;
    return bc_ctrl_init(&s->ctrl, &s->cfg);
}

/* bc_output_t's layout, from which the binding builds its ctypes.Structure
 * (sim_bridge/core.py output_type): name, kind ('r' real_t, 'i' int, 'u' unsigned), offset
 * and size in bytes. The binding checks the result against sizeof and every offset and
 * refuses to load on a mismatch, so a field added to bc_output_t must be listed here. */
#define BC_SHIM_FIELD(f, kind) \
    { #f, kind, (int)offsetof(bc_output_t, f), (int)sizeof(((bc_output_t *)0)->f) }
static const struct { const char *name; int kind, offset, size; } g_out_fields[] = {
    BC_SHIM_FIELD(tau, 'r'), BC_SHIM_FIELD(mode, 'i'), BC_SHIM_FIELD(faults, 'u'),
    BC_SHIM_FIELD(reject, 'i'), BC_SHIM_FIELD(mpc_solved, 'i'), BC_SHIM_FIELD(mpc_code, 'i'),
    BC_SHIM_FIELD(mpc_iters, 'i'), BC_SHIM_FIELD(mpc_flags, 'u'),
    BC_SHIM_FIELD(mpc_grad_norm, 'r'), BC_SHIM_FIELD(idqp_flags, 'u'),
    BC_SHIM_FIELD(idqp_iters, 'i'), BC_SHIM_FIELD(alip, 'r'), BC_SHIM_FIELD(plan, 'r'),
    BC_SHIM_FIELD(com, 'r'), BC_SHIM_FIELD(lc, 'r'), BC_SHIM_FIELD(grf, 'r'),
    BC_SHIM_FIELD(est, 'r'), BC_SHIM_FIELD(foot_scale, 'r'),
};
#define BC_SHIM_NFIELDS ((int)(sizeof g_out_fields / sizeof g_out_fields[0]))

int bc_shim_output_size(void) { return (int)sizeof(bc_output_t); }
int bc_shim_output_nfields(void) { return BC_SHIM_NFIELDS; }
/* Field i: its name (NULL past the end), kind, offset and size. */
const char *bc_shim_output_field(int i, int *kind, int *offset, int *size) {
    if (i < 0 || i >= BC_SHIM_NFIELDS) return NULL;
    *kind = g_out_fields[i].kind;
    *offset = g_out_fields[i].offset;
    *size = g_out_fields[i].size;
    return g_out_fields[i].name;
}

/* mode: 0 whole step, 1 fast step only, 2 MPC step only (out untouched), 3 no-input tick.
 * out is the caller's bc_output_t (a ctypes.Structure of the same layout). */
void bc_shim_step(void *mem, int mode, unsigned seq, unsigned t_us, const double *q,
                  const double *qd, double h_ref, double th_ref, int enable, bc_output_t *out) {
    bc_shim_t *s = (bc_shim_t *)mem;
    bc_input_t in;
    int i;
    in.seq = seq; in.t_us = t_us;
    for (i = 0; i < BC_NQ; i++) { in.q[i] = (real_t)q[i]; in.qd[i] = (real_t)qd[i]; }
    in.h_ref = (real_t)h_ref; in.th_ref = (real_t)th_ref; in.enable = enable;
    if (mode == 2) { bc_ctrl_mpc_step(&s->ctrl); return; }
    memset(out, 0, sizeof *out);
    if (mode == 0) bc_ctrl_step(&s->ctrl, &in, out);
    else if (mode == 1) bc_ctrl_fast_step(&s->ctrl, &in, out);
    else bc_ctrl_no_input(&s->ctrl, t_us, out);
}

void bc_shim_reset(void *mem) { bc_ctrl_reset(&((bc_shim_t *)mem)->ctrl); }
unsigned bc_shim_rejects(void *mem, int reason) {
    return (reason >= 0 && reason < BC_REJ_N) ? ((bc_shim_t *)mem)->ctrl.isr.rejects[reason] : 0u;
}

/* Kinematics: out = com2 comd2 jc6 jcdqd2 d9 h3 lc al3 aldqd l_ankle pc6 th3 (39). */
void bc_shim_model_eval(const double *q, const double *qd, double *out) {
    bc_model_t m;
    bc_kin_t k;
    real_t rq[BC_NQ], rqd[BC_NQ];
    int i, j, n = 0;
    bc_model_default(&m);
    for (i = 0; i < BC_NQ; i++) { rq[i] = (real_t)q[i]; rqd[i] = (real_t)qd[i]; }
    bc_model_eval(&m, rq, rqd, &k);
    for (i = 0; i < 2; i++) out[n++] = (double)k.com[i];
    for (i = 0; i < 2; i++) out[n++] = (double)k.comd[i];
    for (i = 0; i < 2; i++) for (j = 0; j < 3; j++) out[n++] = (double)k.jc[i][j];
    for (i = 0; i < 2; i++) out[n++] = (double)k.jcdqd[i];
    for (i = 0; i < 3; i++) for (j = 0; j < 3; j++) out[n++] = (double)k.d[i][j];
    for (i = 0; i < 3; i++) out[n++] = (double)k.h[i];
    out[n++] = (double)k.lc;
    for (i = 0; i < 3; i++) out[n++] = (double)k.al[i];
    out[n++] = (double)k.aldqd;
    out[n++] = (double)k.l_ankle;
    for (i = 0; i < 3; i++) for (j = 0; j < 2; j++) out[n++] = (double)k.pc[i][j];
    for (i = 0; i < 3; i++) out[n++] = (double)k.th[i];
}

int bc_shim_stance(double h, double *q) {
    bc_model_t m;
    real_t rq[BC_NQ];
    int err, i;
    bc_model_default(&m);
    err = bc_model_stance(&m, (real_t)h, rq);
    for (i = 0; i < BC_NQ; i++) q[i] = (double)rq[i];
    return err;
}

static bc_mpc_cfg_t g_mcfg;
static bc_mpc_prob_t g_prob;
static bc_mpc_ws_t g_ws;

/* Standalone MPC problem: solver, horizon, cp_form, disc, height z. */
int bc_shim_mpc_setup(int solver, int horizon, int cp_form, int disc, double z) {
    bc_mpc_cfg_default(&g_mcfg);
    g_mcfg.solver = solver ? BC_SOLVER_NGD : BC_SOLVER_NEWTON;
    g_mcfg.horizon = horizon;
    g_mcfg.cp_form = cp_form ? BC_CP_SEED : BC_CP_DCM;
    g_mcfg.disc = disc ? BC_DISC_EULER : BC_DISC_ZOH;
    g_ws.valid = 0;
    return bc_mpc_setup(&g_mcfg, BC_R(40.0), BC_R(9.81), (real_t)z, &g_prob);
}

/* prob = zeta vmax0 vmax1 c0 c1 ad(4) bd(4) */
void bc_shim_mpc_prob(double *out) {
    int i, j, n = 0;
    out[n++] = (double)g_prob.zeta;
    out[n++] = (double)g_prob.vmax[0]; out[n++] = (double)g_prob.vmax[1];
    out[n++] = (double)g_prob.c[0]; out[n++] = (double)g_prob.c[1];
    for (i = 0; i < 2; i++) for (j = 0; j < 2; j++) out[n++] = (double)g_prob.alip.ad[i][j];
    for (i = 0; i < 2; i++) for (j = 0; j < 2; j++) out[n++] = (double)g_prob.alip.bd[i][j];
}

/* Solve; warm uses V_io as the start. info = code iters cost grad_norm flags. */
void bc_shim_mpc_solve(const double *s0, const double *vprev, int warm, int max_iter,
                       double *v_io, double *info) {
    real_t rs[2], rv[2];
    bc_mpc_result_t r;
    int k, n = g_prob.horizon;
    rs[0] = (real_t)s0[0]; rs[1] = (real_t)s0[1];
    rv[0] = (real_t)vprev[0]; rv[1] = (real_t)vprev[1];
    if (warm) {
        for (k = 0; k < n; k++) { g_ws.v[k][0] = (real_t)v_io[2 * k]; g_ws.v[k][1] = (real_t)v_io[2 * k + 1]; }
        g_ws.valid = 1;
    }
    bc_mpc_solve(&g_mcfg, &g_prob, &g_ws, rs, rv, warm, max_iter, &r);
    for (k = 0; k < n; k++) { v_io[2 * k] = (double)g_ws.v[k][0]; v_io[2 * k + 1] = (double)g_ws.v[k][1]; }
    info[0] = r.code; info[1] = r.iters; info[2] = (double)r.cost; info[3] = (double)r.grad_norm;
    info[4] = r.flags;
}

double bc_shim_mpc_cost(const double *s0, const double *vprev, const double *v) {
    real_t rs[2], rv[2], vv[2 * BC_P_MAX];
    int k;
    rs[0] = (real_t)s0[0]; rs[1] = (real_t)s0[1];
    rv[0] = (real_t)vprev[0]; rv[1] = (real_t)vprev[1];
    for (k = 0; k < 2 * g_prob.horizon; k++) vv[k] = (real_t)v[k];
    g_ws.zeta_eff = g_prob.zeta;
    return (double)bc_mpc_cost(&g_mcfg, &g_prob, &g_ws, rs, rv, vv);
}

/* Dense QP: min 1/2 x'Gx + g'x s.t. Cx >= d. Returns a bc_err_t; iters in *iters. */
int bc_shim_qp_solve(int n, int m, const double *G, const double *g, const double *C,
                     const double *d, int max_iter, double *x, double *lam, int *iters) {
    static bc_qp_t qp;
    int i, err;
    if (n < 1 || n > BC_QP_NMAX || m < 0 || m > BC_QP_MMAX) return BC_ERR_ARG;
    qp.n = n; qp.m = m;
    for (i = 0; i < n * n; i++) qp.G[i] = (real_t)G[i];
    for (i = 0; i < n; i++) qp.g[i] = (real_t)g[i];
    for (i = 0; i < m * n; i++) qp.C[i] = (real_t)C[i];
    for (i = 0; i < m; i++) qp.d[i] = (real_t)d[i];
    err = bc_qp_solve(&qp, max_iter, BC_REAL_IS_FLOAT ? BC_R(1e-5) : BC_R(1e-9));
    for (i = 0; i < n; i++) x[i] = (double)qp.x[i];
    for (i = 0; i < m; i++) lam[i] = (double)qp.lam[i];
    *iters = qp.iters;
    return err;
}

/* ID-QP at (q, qd) with refs = h_ref th_ref lc_ref lc_rate ua_ref u_prev(3). Exports the
 * QP it solved (G 9, g 3, C m x 3, d m; m in *m_out) and tau (3), qdd (3), flags. */
int bc_shim_idqp(const double *q, const double *qd, const double *refs, double *G, double *g,
                 double *C, double *d, int *m_out, double *tau, double *qdd, int *flags) {
    static bc_qp_t qp;
    bc_model_t m;
    bc_idqp_cfg_t cfg;
    bc_kin_t k;
    bc_idqp_ref_t ref;
    bc_idqp_out_t o;
    real_t rq[BC_NQ], rqd[BC_NQ];
    int i;
    bc_model_default(&m);
    bc_idqp_cfg_default(&cfg);
    for (i = 0; i < BC_NQ; i++) { rq[i] = (real_t)q[i]; rqd[i] = (real_t)qd[i]; }
    bc_model_eval(&m, rq, rqd, &k);
    bc_idqp_ref_default(&ref);
    ref.h_ref = (real_t)refs[0]; ref.th_ref = (real_t)refs[1]; ref.lc_ref = (real_t)refs[2];
    ref.hd_ref = ref.hdd_ref = ref.thd_ref = ref.thdd_ref = BC_R(0.0);
    ref.lc_rate = (real_t)refs[3]; ref.ua_ref = (real_t)refs[4];
    for (i = 0; i < BC_NQ; i++) ref.u_prev[i] = (real_t)refs[5 + i];
    ref.recover = BC_R(0.0);
    bc_idqp_solve(&cfg, &m, &k, rq, rqd, &ref, &qp, &o);
    for (i = 0; i < 9; i++) G[i] = (double)qp.G[i];
    for (i = 0; i < 3; i++) { g[i] = (double)qp.g[i]; tau[i] = (double)o.tau[i]; qdd[i] = (double)o.qdd[i]; }
    for (i = 0; i < qp.m * 3; i++) C[i] = (double)qp.C[i];
    for (i = 0; i < qp.m; i++) d[i] = (double)qp.d[i];
    *m_out = qp.m;
    *flags = (int)o.flags;
    return o.err;
}
