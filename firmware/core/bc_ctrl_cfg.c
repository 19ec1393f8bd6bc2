/* bc_ctrl_cfg_validate (module ctrl, declared in bc_ctrl.h; a file of its own so that the
 * tick's file stays the tick): the settings as a whole, before bc_ctrl_init uses any.
 * The ranges are those of docs/firmware.md, "Settings". Every test is written so that NaN
 * fails it (a comparison with NaN is false). */
#include "bc_ctrl.h"

#define BC_CFG_STR_(id, name) name,
static const char *const g_cfg_names[BC_CFG_N] = { BC_CFG_FIELDS(BC_CFG_STR_) };
#undef BC_CFG_STR_

const char *bc_cfg_field_str(int field) {
    return (field >= 0 && field < BC_CFG_N) ? g_cfg_names[field] : "?";
}

/* lo <= x <= hi, finite */
static int in_range(real_t x, real_t lo, real_t hi) { return x >= lo && x <= hi; }
/* 0 < x, finite */
static int pos(real_t x) { return x > BC_R(0.0) && bc_isfinite(x); }
/* 0 <= x, finite */
static int nonneg(real_t x) { return x >= BC_R(0.0) && bc_isfinite(x); }

static int fail(int *field, int id) {
    if (field) *field = id;
    return BC_ERR_CONFIG;
}
#define BC_CFG_CHECK(cond, id) do { if (!(cond)) return fail(field, BC_CFG_##id); } while (0)

int bc_ctrl_cfg_validate(const bc_ctrl_cfg_t *c, int *field) {
    const bc_mpc_cfg_t *m;
    const bc_idqp_cfg_t *q;
    int i;
    real_t dt, mg, window;
    if (field) *field = BC_CFG_NONE;
    if (!c) return BC_ERR_ARG;
    m = &c->mpc;
    q = &c->idqp;
    /* Model: masses and lengths divide (ALIP, torso stiffness, capture point). */
    for (i = 0; i < BC_NQ; i++) {
        BC_CFG_CHECK(pos(c->model.len[i]), MODEL_LEN);
        BC_CFG_CHECK(pos(c->model.mass[i]), MODEL_MASS);
        BC_CFG_CHECK(nonneg(c->model.inertia[i]), MODEL_INERTIA);
    }
    BC_CFG_CHECK(pos(c->model.g), MODEL_G);
    mg = bc_model_total_mass(&c->model) * c->model.g;
    /* Tick: 0.1..20 ms; it is the estimators' and filters' Euler step. */
    BC_CFG_CHECK(c->tick_us >= 100u && c->tick_us <= 20000u, TICK_US);
    dt = (real_t)c->tick_us * BC_R(1e-6);
    BC_CFG_CHECK(c->mpc_period_ticks >= 1 && c->mpc_period_ticks <= 1000, MPC_PERIOD_TICKS);
    BC_CFG_CHECK(c->mpc_iters_tick >= 1 && c->mpc_iters_tick <= BC_CTRL_ITERS_MAX, MPC_ITERS_TICK);
    /* MPC. Loop bounds: horizon, line searches; the Riccati pivots need w_v2 > 0 (w_d[1]
     * may be 0) and Levenberg damping > 0. */
    BC_CFG_CHECK(m->horizon >= 1 && m->horizon <= BC_P_MAX, MPC_HORIZON);
    BC_CFG_CHECK(in_range(m->dt, BC_R(1e-3), BC_R(1.0)), MPC_DT);
    /* the applied-input ring holds one window of solves */
    window = m->dt * BC_R(1e6) / ((real_t)c->tick_us * (real_t)c->mpc_period_ticks);
    BC_CFG_CHECK(window < (real_t)BC_VHIST_MAX + BC_R(0.5), MPC_DT);
    BC_CFG_CHECK(nonneg(m->w_s[0]) && nonneg(m->w_s[1]), MPC_W_S);
    BC_CFG_CHECK(nonneg(m->w_d[0]) && nonneg(m->w_d[1]), MPC_W_D);
    BC_CFG_CHECK(pos(m->w_v2), MPC_W_V2);
    BC_CFG_CHECK(pos(m->w_cp), MPC_W_CP);
    BC_CFG_CHECK(pos(m->d_max), MPC_D_MAX);
    BC_CFG_CHECK(bc_isfinite(m->lc_max), MPC_LC_MAX);   /* <= 0: derived (bc_mpc_setup) */
    BC_CFG_CHECK(m->cp_form == BC_CP_DCM || m->cp_form == BC_CP_SEED, MPC_CP_FORM);
    BC_CFG_CHECK(m->disc == BC_DISC_ZOH || m->disc == BC_DISC_EULER, MPC_DISC);
    BC_CFG_CHECK(m->solver == BC_SOLVER_NEWTON || m->solver == BC_SOLVER_NGD, MPC_SOLVER);
    BC_CFG_CHECK(nonneg(m->eps_cost), MPC_EPS_COST);
    BC_CFG_CHECK(nonneg(m->eps_grad), MPC_EPS_GRAD);
    BC_CFG_CHECK(nonneg(m->eps_step), MPC_EPS_STEP);
    BC_CFG_CHECK(m->ls_beta > BC_R(0.0) && m->ls_beta < BC_R(1.0), MPC_LS_BETA);
    BC_CFG_CHECK(m->ls_c1 > BC_R(0.0) && m->ls_c1 < BC_R(1.0), MPC_LS_C1);
    BC_CFG_CHECK(m->ls_max >= 1 && m->ls_max <= BC_CTRL_LS_MAX, MPC_LS_MAX);
    BC_CFG_CHECK(m->ls_max_warm >= 1 && m->ls_max_warm <= BC_CTRL_LS_WARM_MAX, MPC_LS_MAX_WARM);
    BC_CFG_CHECK(m->ftb_tau > BC_R(0.0) && m->ftb_tau < BC_R(1.0), MPC_FTB_TAU);
    BC_CFG_CHECK(pos(m->ngd_alpha0), MPC_NGD_ALPHA0);
    BC_CFG_CHECK(pos(m->lm_lambda), MPC_LM_LAMBDA);
    BC_CFG_CHECK(m->relax_margin > BC_R(0.0) && m->relax_margin < BC_R(1.0), MPC_RELAX_MARGIN);
    BC_CFG_CHECK(m->guess_clip > BC_R(0.0) && m->guess_clip <= BC_R(1.0), MPC_GUESS_CLIP);
    /* ID-QP: G = sum of w r r^T + w_du D^T D is positive definite only with w_du > 0 and
     * no negative weight. */
    BC_CFG_CHECK(nonneg(q->kp_h) && nonneg(q->kd_h) && nonneg(q->kp_t) && nonneg(q->kd_t)
                 && nonneg(q->k_l), IDQP_GAINS);
    BC_CFG_CHECK(nonneg(q->w_h) && nonneg(q->w_t) && nonneg(q->w_l) && nonneg(q->w_ua)
                 && nonneg(q->w_t_rec) && nonneg(q->w_l_rec) && nonneg(q->w_ua_rec),
                 IDQP_WEIGHTS);
    BC_CFG_CHECK(in_range(q->ua_fz_rec, BC_R(0.0), BC_R(1.0)), IDQP_UA_FZ_REC);
    BC_CFG_CHECK(pos(q->w_du), IDQP_W_DU);
    BC_CFG_CHECK(pos(q->tau_max), IDQP_TAU_MAX);
    BC_CFG_CHECK(pos(q->mu), IDQP_MU);
    BC_CFG_CHECK(pos(q->d_foot), IDQP_D_FOOT);
    BC_CFG_CHECK(nonneg(q->fz_min) && q->fz_min < mg, IDQP_FZ_MIN);   /* stance feasible */
    BC_CFG_CHECK(nonneg(q->q_margin), IDQP_Q_MARGIN);
    for (i = 0; i < BC_NQ; i++)
        BC_CFG_CHECK(bc_isfinite(q->q_min[i]) && bc_isfinite(q->q_max[i])
                     && q->q_max[i] - q->q_min[i] > BC_R(2.0) * q->q_margin, IDQP_Q_LIMITS);
    BC_CFG_CHECK(pos(q->t_stop), IDQP_T_STOP);
    for (i = 0; i < BC_NQ; i++)
        BC_CFG_CHECK(q->jl_damp[i] >= BC_R(0.5) && q->jl_damp[i] <= BC_R(3.0), IDQP_JL_DAMP);
    BC_CFG_CHECK(q->max_iter >= 1 && q->max_iter <= BC_CTRL_QP_ITER_MAX, IDQP_MAX_ITER);
    /* Input checks and references. bc_mpc_setup accepts heights in (0.2, 3) m. */
    BC_CFG_CHECK(pos(c->q_abs_max), Q_ABS_MAX);
    BC_CFG_CHECK(pos(c->qd_abs_max), QD_ABS_MAX);
    BC_CFG_CHECK(c->h_ref_min > BC_R(0.2), H_REF_MIN);
    BC_CFG_CHECK(c->h_ref_max > c->h_ref_min && c->h_ref_max < BC_R(3.0), H_REF_MAX);
    BC_CFG_CHECK(c->th_ref_tol > BC_R(0.0) && c->th_ref_tol <= BC_R(1.5707963267948966),
                 TH_REF_TOL);
    /* Safety: streak lengths of at least one tick. */
    BC_CFG_CHECK(c->watchdog_us >= c->tick_us, WATCHDOG_US);
    BC_CFG_CHECK(c->reject_max >= 1, REJECT_MAX);
    BC_CFG_CHECK(c->solver_fail_max >= 1, SOLVER_FAIL_MAX);
    BC_CFG_CHECK(c->sat_ticks_max >= 1, SAT_TICKS_MAX);
    BC_CFG_CHECK(c->fall_ticks_max >= 1, FALL_TICKS_MAX);
    BC_CFG_CHECK(pos(c->fall_cp_max), FALL_CP_MAX);
    BC_CFG_CHECK(nonneg(c->kd_damp), KD_DAMP);
    /* Reference filters (semi-implicit Euler): stable and damped for omega dt <= 0.5. */
    BC_CFG_CHECK(pos(c->ref_omega) && c->ref_omega * dt <= BC_R(0.5), REF_OMEGA);
    BC_CFG_CHECK(pos(c->ref_th_omega) && c->ref_th_omega * dt <= BC_R(0.5), REF_TH_OMEGA);
    BC_CFG_CHECK(pos(c->ref_acc_max), REF_ACC_MAX);
    BC_CFG_CHECK(pos(c->ref_th_acc_max), REF_TH_ACC_MAX);
    BC_CFG_CHECK(nonneg(c->mpc_z_tol), MPC_Z_TOL);
    BC_CFG_CHECK(nonneg(c->mpc_k_tol), MPC_K_TOL);
    /* Recovery: the band divides by rec_cp_hi - rec_cp_lo, the release by rec_release_s. */
    BC_CFG_CHECK(nonneg(c->rec_cp_lo), REC_CP_LO);
    BC_CFG_CHECK(c->rec_cp_hi > c->rec_cp_lo && bc_isfinite(c->rec_cp_hi), REC_CP_HI);
    BC_CFG_CHECK(pos(c->rec_release_s), REC_RELEASE_S);
    BC_CFG_CHECK(pos(c->rec_lc_max_fwd), REC_LC_MAX_FWD);
    BC_CFG_CHECK(pos(c->rec_lc_max_back), REC_LC_MAX_BACK);
    BC_CFG_CHECK(nonneg(c->rec_dh_fwd), REC_DH_FWD);
    BC_CFG_CHECK(nonneg(c->rec_rise_v), REC_RISE_V);   /* 0: the rise does not wait for speed */
    BC_CFG_CHECK(nonneg(c->rec_dh_back), REC_DH_BACK);
    /* Offset-free estimator. Observer poles (explicit Euler): omega dt <= 0.5. */
    BC_CFG_CHECK(nonneg(c->qd_lpf_hz) && c->qd_lpf_hz * dt <= BC_R(0.5), QD_LPF_HZ); /* Nyquist */
    BC_CFG_CHECK(pos(c->est_w_omega) && c->est_w_omega * dt <= BC_R(0.5), EST_W_OMEGA);
    BC_CFG_CHECK(nonneg(c->est_w_max), EST_W_MAX);
    BC_CFG_CHECK(c->est_l_omega >= BC_R(0.0) && c->est_l_omega * dt <= BC_R(0.5), EST_L_OMEGA);
    BC_CFG_CHECK(pos(c->est_l_gate), EST_L_GATE);
    BC_CFG_CHECK(c->est_l_hold >= BC_R(0.0) && c->est_l_hold <= BC_R(1.0), EST_L_HOLD);
    BC_CFG_CHECK(pos(c->est_w_gate), EST_W_GATE);
    BC_CFG_CHECK(pos(c->est_w_gate_rec), EST_W_GATE_REC);
    BC_CFG_CHECK(nonneg(c->est_th_rate) && c->est_th_rate * dt <= BC_R(0.5), EST_TH_RATE);
    BC_CFG_CHECK(nonneg(c->est_th_max), EST_TH_MAX);
    BC_CFG_CHECK(nonneg(c->est_k_rate) && c->est_k_rate * dt <= BC_R(1.0), EST_K_RATE);
    BC_CFG_CHECK(pos(c->est_qd_still), EST_QD_STILL);
    BC_CFG_CHECK(pos(c->est_cp_still), EST_CP_STILL);
    BC_CFG_CHECK(pos(c->est_k_min), EST_K_MIN);   /* k m g divides (foot_scale) */
    BC_CFG_CHECK(c->est_k_max > c->est_k_min && bc_isfinite(c->est_k_max), EST_K_MAX);
    BC_CFG_CHECK(c->mass_unc0 >= BC_R(0.0) && c->mass_unc0 < BC_R(1.0), MASS_UNC0);
    BC_CFG_CHECK(in_range(c->mass_unc_min, BC_R(0.0), c->mass_unc0), MASS_UNC_MIN);
    BC_CFG_CHECK(pos(c->est_z_omega) && c->est_z_omega * dt <= BC_R(0.5), EST_Z_OMEGA);
    BC_CFG_CHECK(c->fz_noise >= BC_R(0.0) && c->fz_noise < BC_R(1.0), FZ_NOISE);
    BC_CFG_CHECK(pos(c->est_ev_k), EST_EV_K);     /* both divide (foot_scale) */
    BC_CFG_CHECK(pos(c->est_ev_x), EST_EV_X);
    BC_CFG_CHECK(c->torque_unc >= BC_R(0.0) && c->torque_unc < BC_R(1.0), TORQUE_UNC);
    return BC_OK;
}
