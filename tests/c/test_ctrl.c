#include <string.h>
#include "bc_test.h"
#include "bc_ctrl.h"

static bc_ctrl_cfg_t cfg;
static bc_ctrl_t ctrl;

static void make_input(bc_input_t *in, uint32_t seq, const real_t q[3]) {
    int i;
    in->seq = seq; in->t_us = seq * 1000u;
    for (i = 0; i < 3; i++) { in->q[i] = q[i]; in->qd[i] = BC_R(0.0); }
    in->h_ref = BC_R(0.9); in->th_ref = BC_R(1.5707963267948966); in->enable = 1;
}

static int torques_ok(const bc_output_t *o) {
    int i, ok = 1;
    for (i = 0; i < 3; i++) ok &= bc_isfinite(o->tau[i]) && bc_fabs(o->tau[i]) <= cfg.idqp.tau_max;
    return ok;
}

/* INIT -> STANDBY at init; STANDBY -> BALANCE on enable; BALANCE -> STANDBY on disable;
 * a single bad sample of each kind is held, not latched; the watchdog latches. */
static void test_mode_machine(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3];
    volatile real_t zero = BC_R(0.0);
    uint32_t s = 1u;
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    BC_CHECK(ctrl.isr.mode == BC_MODE_STANDBY);
    make_input(&in, s++, q); in.enable = 0;
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_STANDBY);
    make_input(&in, s++, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u && torques_ok(&o));
    BC_CHECK(o.mpc_solved);
    make_input(&in, s++, q); in.enable = 0;
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_STANDBY);
    make_input(&in, s++, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_BALANCE);
    /* Each kind of bad sample, once: rejected with its reason, counted, no fault and no
     * state change; the tick holds the last torque (as bc_ctrl_no_input does). */
    {
        int kind;
        for (kind = 0; kind < 4; kind++) {
            static const int why[4] = { BC_REJ_NONFINITE, BC_REJ_SEQ, BC_REJ_STALE, BC_REJ_RANGE };
            static bc_isr_state_t before;
            bc_output_t prev;
            make_input(&in, s++, q);
            bc_ctrl_step(&ctrl, &in, &prev);
            before = ctrl.isr;
            make_input(&in, s, q);
            if (kind == 0) in.q[1] = zero / zero;
            else if (kind == 1) in.seq = s - 3u;                /* out of order */
            else if (kind == 2) in.t_us = ctrl.isr.last_t_us;   /* seq advances, time not */
            else in.qd[0] = BC_R(1e6);
            bc_ctrl_step(&ctrl, &in, &o);
            BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u && o.reject == why[kind]);
            BC_CHECK(memcmp(o.tau, prev.tau, sizeof o.tau) == 0 && torques_ok(&o));
            BC_CHECK(ctrl.isr.rejects[why[kind]] == before.rejects[why[kind]] + 1u);
            BC_CHECK(ctrl.isr.last_seq == before.last_seq && ctrl.isr.last_t_us == before.last_t_us);
            BC_CHECK(memcmp(ctrl.isr.q, before.q, sizeof before.q) == 0
                     && memcmp(ctrl.isr.qd, before.qd, sizeof before.qd) == 0
                     && memcmp(ctrl.isr.hf, before.hf, sizeof before.hf) == 0
                     && memcmp(ctrl.isr.s, before.s, sizeof before.s) == 0);
            BC_CHECK(ctrl.isr.reject_streak == 1);
        }
        make_input(&in, s++, q);
        bc_ctrl_step(&ctrl, &in, &o);
        BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u && o.reject == BC_REJ_NONE);
        BC_CHECK(ctrl.isr.reject_streak == 0);
    }
    /* watchdog: no new input for longer than watchdog_us */
    make_input(&in, s++, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_BALANCE);
    bc_ctrl_no_input(&ctrl, in.t_us + cfg.watchdog_us / 2u, &o);
    BC_CHECK(o.mode == BC_MODE_BALANCE);
    bc_ctrl_no_input(&ctrl, in.t_us + cfg.watchdog_us + 1000u, &o);
    BC_CHECK(o.mode == BC_MODE_FAULT && (o.faults & BC_FAULT_WATCHDOG) && torques_ok(&o));
}

/* Joint at its limit, and a bad configuration. */
static void test_faults_config(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3];
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    q[1] = cfg.idqp.q_min[1];
    make_input(&in, 1u, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_FAULT && (o.faults & BC_FAULT_JOINT) && torques_ok(&o));
    cfg.mpc.horizon = BC_P_MAX + 1;
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_ERR_CONFIG);
    cfg.mpc.horizon = 10;
    cfg.mpc_period_ticks = 0;
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_ERR_CONFIG);
}

/* Split form: fast steps use the plan the MPC step publishes (hand-off sequence). */
static void test_split_handoff(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3];
    uint32_t seq0;
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    q[0] -= BC_R(0.02);   /* shank tilted forward: COM ahead of the ankle */
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    make_input(&in, 1u, q);
    bc_ctrl_fast_step(&ctrl, &in, &o);
    BC_CHECK(!o.mpc_solved && o.plan[1] == BC_R(0.0));
    seq0 = ctrl.xfer.plans[ctrl.xfer.plan_idx].seq;
    BC_CHECK((ctrl.xfer.snap_seq & 1u) == 0u && ctrl.xfer.snap.valid);
    bc_ctrl_mpc_step(&ctrl);
    BC_CHECK(ctrl.xfer.plans[ctrl.xfer.plan_idx].seq == seq0 + 1u);
    make_input(&in, 2u, q);
    bc_ctrl_fast_step(&ctrl, &in, &o);
    BC_CHECK(o.plan[1] != BC_R(0.0));   /* leaning forward: ankle torque planned */
    BC_CHECK(o.plan[1] < BC_R(0.0));
    BC_CHECK(torques_ok(&o));
}

/* The MPC's ankle-torque bound follows the load scale the vertical observer found: k m g
 * d_max once k has moved more than mpc_k_tol, the model's m g d_max again when it returns,
 * and a change within the tolerance keeps the bound (and the warm start). */
static void test_mpc_ankle_bound_follows_load(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3], mgd;
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    mgd = bc_model_total_mass(&cfg.model) * cfg.model.g * cfg.mpc.d_max;
    make_input(&in, 1u, q);
    bc_ctrl_fast_step(&ctrl, &in, &o);
    bc_ctrl_mpc_step(&ctrl);
    BC_CHECK_NEAR(ctrl.task.prob.vmax[1], mgd, BC_R(1e-4) * mgd);
    ctrl.xfer.snap.k_load = BC_R(1.25);          /* what the ISR would publish */
    bc_ctrl_mpc_step(&ctrl);
    BC_CHECK_NEAR(ctrl.task.prob.vmax[1], BC_R(1.25) * mgd, BC_R(1e-4) * mgd);
    ctrl.xfer.snap.k_load = BC_R(1.25) + BC_R(0.5) * cfg.mpc_k_tol;
    bc_ctrl_mpc_step(&ctrl);
    BC_CHECK_NEAR(ctrl.task.prob.vmax[1], BC_R(1.25) * mgd, BC_R(1e-4) * mgd);
    ctrl.xfer.snap.k_load = BC_R(1.0);
    bc_ctrl_mpc_step(&ctrl);
    BC_CHECK_NEAR(ctrl.task.prob.vmax[1], mgd, BC_R(1e-4) * mgd);
    /* And the ISR publishes its k_load with the state. */
    ctrl.isr.k_load = BC_R(0.9);
    make_input(&in, 2u, q);
    bc_ctrl_fast_step(&ctrl, &in, &o);
    BC_CHECK(ctrl.xfer.snap.k_load == ctrl.isr.k_load);
}

/* The MPC's L: a step of the measured L below est_l_gate (an encoder LSB) reaches the
 * plan as the filter's 1/est_l_omega lag; one above it (a push) at once, and for est_l_hold
 * after it even when the next steps are small; est_l_hold = 0 still restarts on the step. */
static void test_mpc_l_filter(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3], l0, dl;
    uint32_t seq = 1u;
    int k, hold;
    for (hold = 0; hold < 2; hold++) {
        bc_ctrl_cfg_default(&cfg);
        if (!hold) cfg.est_l_hold = BC_R(0.0);
        BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
        BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
        for (k = 0; k < 20; k++) { make_input(&in, seq++, q); bc_ctrl_fast_step(&ctrl, &in, &o); }
        BC_CHECK(o.mode == BC_MODE_BALANCE);
        l0 = ctrl.isr.s[1];
        /* small: an ankle velocity step that moves L by about half the gate */
        make_input(&in, seq++, q);
        in.qd[0] = BC_R(0.01);
        bc_ctrl_fast_step(&ctrl, &in, &o);
        dl = ctrl.isr.s[1] - l0;
        BC_CHECK(bc_fabs(dl) > BC_R(0.1) && bc_fabs(dl) < cfg.est_l_gate);
        BC_CHECK(bc_fabs(ctrl.xfer.snap.s[1] - l0) < BC_R(0.1) * bc_fabs(dl));
        /* large: a push-sized step, taken at once */
        make_input(&in, seq++, q);
        in.qd[0] = BC_R(0.3);
        bc_ctrl_fast_step(&ctrl, &in, &o);
        BC_CHECK(bc_fabs(ctrl.isr.s[1] - l0) > cfg.est_l_gate);
        BC_CHECK(ctrl.xfer.snap.s[1] == ctrl.isr.s[1]);
        /* 20 ms on (the velocity low-pass settles), then a small change: measured while
         * the hold lasts, filtered without it */
        for (k = 0; k < 20; k++) {
            make_input(&in, seq++, q);
            in.qd[0] = BC_R(0.3);
            bc_ctrl_fast_step(&ctrl, &in, &o);
        }
        make_input(&in, seq++, q);
        in.qd[0] = BC_R(0.31);
        bc_ctrl_fast_step(&ctrl, &in, &o);
        if (hold) BC_CHECK(ctrl.xfer.snap.s[1] == ctrl.isr.s[1]);
        else BC_CHECK(ctrl.xfer.snap.s[1] != ctrl.isr.s[1]);
    }
}

/* Recovery blend: full at a capture point past rec_cp_hi (torso reference pulled to the
 * measured torso, MPC L_c bound widened), released at exactly 1/rec_release_s per second,
 * nominal again (bound restored) once released. */
static void test_recovery_blend(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3], qn[3], step, lc_nom;
    uint32_t s = 1u;
    int k;
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), qn) == BC_OK);
    for (k = 0; k < 3; k++) q[k] = qn[k];
    q[0] -= BC_R(0.13);   /* shank tilted forward: COM about 0.11 m ahead, at rest */
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    lc_nom = ctrl.task.prob.vmax[0];
    BC_CHECK(lc_nom < cfg.rec_lc_max_fwd && lc_nom < cfg.rec_lc_max_back);
    make_input(&in, s++, qn);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_BALANCE && ctrl.isr.recover == BC_R(0.0));
    BC_CHECK(ctrl.task.prob.vmax[0] == lc_nom);
    make_input(&in, s++, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(ctrl.isr.kin.com[0] > cfg.rec_cp_hi && ctrl.isr.recover == BC_R(1.0));
    BC_CHECK(ctrl.task.prob.vmax[0] == cfg.rec_lc_max_fwd);   /* cp > 0: forward */
    BC_CHECK(bc_fabs(ctrl.isr.tf[0] - ctrl.isr.kin.th[2]) < BC_R(1e-6) && ctrl.isr.tf[2] == BC_R(0.0));
    BC_CHECK(o.faults == 0u && torques_ok(&o));
    step = (real_t)cfg.tick_us * BC_R(1e-6) / cfg.rec_release_s;
    make_input(&in, s++, qn);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(bc_fabs(ctrl.isr.recover - (BC_R(1.0) - step)) < BC_R(1e-5));
    for (k = 0; k < 600; k++) { make_input(&in, s++, qn); bc_ctrl_step(&ctrl, &in, &o); }
    BC_CHECK(ctrl.isr.recover == BC_R(0.0) && ctrl.task.prob.vmax[0] == lc_nom);
    BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u && torques_ok(&o));
}

/* Backward recovery (capture point behind the heel) lowers the height reference towards
 * h_ref - rec_dh_back; a forward one leaves the filtered reference alone. */
static void test_recovery_squat(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3], qn[3];
    uint32_t s = 1u;
    int k, dir;
    for (dir = -1; dir <= 1; dir += 2) {
        bc_ctrl_cfg_default(&cfg);
        BC_CHECK(cfg.rec_dh_back > BC_R(0.0));
        BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), qn) == BC_OK);
        for (k = 0; k < 3; k++) q[k] = qn[k];
        q[0] += (real_t)dir * BC_R(0.13);   /* dir -1: COM ahead; +1: COM behind the ankle */
        BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
        make_input(&in, s++, qn);
        bc_ctrl_step(&ctrl, &in, &o);
        BC_CHECK(bc_fabs(ctrl.isr.hf[0] - BC_R(0.9)) < BC_R(1e-4));
        for (k = 0; k < 100; k++) { make_input(&in, s++, q); bc_ctrl_step(&ctrl, &in, &o); }
        BC_CHECK(ctrl.isr.recover == BC_R(1.0) && (dir > 0 ? ctrl.isr.cp < BC_R(0.0) : ctrl.isr.cp > BC_R(0.0)));
        if (dir > 0) BC_CHECK(ctrl.isr.hf[0] < BC_R(0.9) - BC_R(0.005));
        else BC_CHECK(bc_fabs(ctrl.isr.hf[0] - BC_R(0.9)) < BC_R(1e-4));
        BC_CHECK(torques_ok(&o));
        s = 1u;
    }
}

/* Forward recovery with the COM moving forward raises the ID-QP's height target by up to
 * rec_dh_fwd (a knee push: f_z and with it the ankle torque grow); at rest, or backwards,
 * it does not. Compared against the same controller with rec_dh_fwd = 0. */
static void test_recovery_rise(void) {
    bc_input_t in;
    bc_output_t o[2];
    real_t q[3], qn[3], mg;
    int k, rise, moving;
    for (moving = 0; moving <= 1; moving++) {
        for (rise = 0; rise <= 1; rise++) {
            bc_ctrl_cfg_default(&cfg);
            BC_CHECK(cfg.rec_dh_fwd > BC_R(0.0) && cfg.rec_rise_v > BC_R(0.0));
            if (!rise) cfg.rec_dh_fwd = BC_R(0.0);
            BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), qn) == BC_OK);
            for (k = 0; k < 3; k++) q[k] = qn[k];
            q[0] -= BC_R(0.13);   /* COM about 0.11 m ahead of the ankle */
            BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
            make_input(&in, 1u, q);
            if (moving) in.qd[0] = BC_R(-0.5);   /* shank tipping forward: COM about +0.45 m/s */
            bc_ctrl_step(&ctrl, &in, &o[rise]);
            BC_CHECK(ctrl.isr.recover == BC_R(1.0) && ctrl.isr.cp > BC_R(0.0));
            BC_CHECK(o[rise].faults == 0u && torques_ok(&o[rise]));
        }
        mg = bc_model_total_mass(&cfg.model) * cfg.model.g;
        if (moving) {
            BC_CHECK(ctrl.isr.kin.comd[0] > cfg.rec_rise_v);
            BC_CHECK(o[1].grf[1] > o[0].grf[1] + BC_R(0.2) * mg);
            BC_CHECK(o[1].tau[0] > o[0].tau[0] + BC_R(1.0));   /* more toe torque (+2.7 N m) */
        } else {
            BC_CHECK(bc_fabs(o[1].grf[1] - o[0].grf[1]) < BC_R(1e-3) * mg);
        }
    }
}

/* bc_ctrl_cfg_validate: the defaults pass; each bad setting gives BC_ERR_CONFIG naming its
 * field, and bc_ctrl_init refuses it with the same field. */
static int cfg_rejects(const char *what, int id, const char *name) {
    int f = -1, ok;
    ok = bc_ctrl_cfg_validate(&cfg, &f) == BC_ERR_CONFIG && f == id
         && bc_ctrl_init(&ctrl, &cfg) == BC_ERR_CONFIG && ctrl.cfg_field == id
         && strcmp(bc_cfg_field_str(id), name) == 0;
    if (!ok) printf("  config case %s: field %d (%s), expected %s\n", what, f,
                    bc_cfg_field_str(f), name);
    return ok;
}
#define BC_BAD_CFG(stmt, id, name) do { bc_ctrl_cfg_default(&cfg); stmt; \
    BC_CHECK(cfg_rejects(#stmt, BC_CFG_##id, name)); } while (0)

static void test_cfg_validate(void) {
    volatile real_t zero = BC_R(0.0);
    real_t nan = zero / zero;
    int f = -1, i, j;
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_ctrl_cfg_validate(&cfg, &f) == BC_OK && f == BC_CFG_NONE);
    BC_CHECK(bc_ctrl_cfg_validate(&cfg, NULL) == BC_OK);
    BC_CHECK(bc_ctrl_cfg_validate(NULL, &f) == BC_ERR_ARG);
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK && ctrl.cfg_field == BC_CFG_NONE);
    /* the string table: one distinct, non-empty name per field */
    for (i = 0; i < BC_CFG_N; i++) {
        BC_CHECK(bc_cfg_field_str(i)[0] != '\0' && strcmp(bc_cfg_field_str(i), "?") != 0);
        for (j = 0; j < i; j++) BC_CHECK(strcmp(bc_cfg_field_str(i), bc_cfg_field_str(j)) != 0);
    }
    BC_CHECK(strcmp(bc_cfg_field_str(BC_CFG_N), "?") == 0 && strcmp(bc_cfg_field_str(-1), "?") == 0);
    /* loop bounds: the caps the WCET bound assumes */
    BC_BAD_CFG(cfg.mpc.ls_max = 0, MPC_LS_MAX, "mpc.ls_max");
    BC_BAD_CFG(cfg.mpc.ls_max = BC_CTRL_LS_MAX + 1, MPC_LS_MAX, "mpc.ls_max");
    BC_BAD_CFG(cfg.mpc.ls_max_warm = 0, MPC_LS_MAX_WARM, "mpc.ls_max_warm");
    BC_BAD_CFG(cfg.mpc.ls_max_warm = BC_CTRL_LS_WARM_MAX + 1, MPC_LS_MAX_WARM, "mpc.ls_max_warm");
    BC_BAD_CFG(cfg.idqp.max_iter = 0, IDQP_MAX_ITER, "idqp.max_iter");
    BC_BAD_CFG(cfg.idqp.max_iter = BC_CTRL_QP_ITER_MAX + 1, IDQP_MAX_ITER, "idqp.max_iter");
    BC_BAD_CFG(cfg.mpc_iters_tick = 0, MPC_ITERS_TICK, "mpc_iters_tick");
    BC_BAD_CFG(cfg.mpc_iters_tick = BC_CTRL_ITERS_MAX + 1, MPC_ITERS_TICK, "mpc_iters_tick");
    BC_BAD_CFG(cfg.mpc.horizon = 0, MPC_HORIZON, "mpc.horizon");
    BC_BAD_CFG(cfg.mpc.horizon = BC_P_MAX + 1, MPC_HORIZON, "mpc.horizon");
    BC_BAD_CFG(cfg.mpc_period_ticks = 0, MPC_PERIOD_TICKS, "mpc_period_ticks");
    BC_BAD_CFG(cfg.tick_us = 0u, TICK_US, "tick_us");
    BC_BAD_CFG(cfg.mpc.dt = BC_R(0.2), MPC_DT, "mpc.dt");   /* 200 solves > the ring */
    BC_BAD_CFG(cfg.solver_fail_max = 0, SOLVER_FAIL_MAX, "solver_fail_max");
    BC_BAD_CFG(cfg.fall_ticks_max = 0, FALL_TICKS_MAX, "fall_ticks_max");
    BC_BAD_CFG(cfg.watchdog_us = cfg.tick_us - 1u, WATCHDOG_US, "watchdog_us");
    /* divisions and definiteness */
    BC_BAD_CFG(cfg.mpc.relax_margin = BC_R(0.0), MPC_RELAX_MARGIN, "mpc.relax_margin");
    BC_BAD_CFG(cfg.mpc.relax_margin = BC_R(1.0), MPC_RELAX_MARGIN, "mpc.relax_margin");
    BC_BAD_CFG(cfg.idqp.w_du = BC_R(0.0), IDQP_W_DU, "idqp.w_du");
    BC_BAD_CFG(cfg.idqp.w_du = nan, IDQP_W_DU, "idqp.w_du");
    BC_BAD_CFG(cfg.rec_cp_hi = cfg.rec_cp_lo, REC_CP_HI, "rec_cp_hi");
    BC_BAD_CFG(cfg.rec_release_s = BC_R(0.0), REC_RELEASE_S, "rec_release_s");
    BC_BAD_CFG(cfg.h_ref_max = cfg.h_ref_min, H_REF_MAX, "h_ref_max");
    BC_BAD_CFG(cfg.h_ref_min = BC_R(0.1), H_REF_MIN, "h_ref_min");
    BC_BAD_CFG(cfg.mpc.w_v2 = BC_R(0.0), MPC_W_V2, "mpc.w_v2");
    BC_BAD_CFG(cfg.mpc.w_cp = BC_R(-1.0), MPC_W_CP, "mpc.w_cp");
    BC_BAD_CFG(cfg.mpc.w_s[1] = BC_R(-1.0), MPC_W_S, "mpc.w_s");
    BC_BAD_CFG(cfg.mpc.lm_lambda = BC_R(0.0), MPC_LM_LAMBDA, "mpc.lm_lambda");
    BC_BAD_CFG(cfg.idqp.w_ua_rec = BC_R(-1.0), IDQP_WEIGHTS,
               "idqp.w_h/w_t/w_l/w_ua/w_t_rec/w_l_rec/w_ua_rec");
    BC_BAD_CFG(cfg.idqp.t_stop = BC_R(0.0), IDQP_T_STOP, "idqp.t_stop");
    BC_BAD_CFG(cfg.idqp.jl_damp[2] = BC_R(0.0), IDQP_JL_DAMP, "idqp.jl_damp");   /* no rate term */
    BC_BAD_CFG(cfg.idqp.jl_damp[0] = nan, IDQP_JL_DAMP, "idqp.jl_damp");
    BC_BAD_CFG(cfg.model.mass[2] = BC_R(0.0), MODEL_MASS, "model.mass");
    /* the offset-free estimator */
    BC_BAD_CFG(cfg.qd_lpf_hz = BC_R(-1.0), QD_LPF_HZ, "qd_lpf_hz");
    BC_BAD_CFG(cfg.qd_lpf_hz = BC_R(600.0), QD_LPF_HZ, "qd_lpf_hz");   /* past Nyquist */
    BC_BAD_CFG(cfg.est_l_omega = BC_R(-1.0), EST_L_OMEGA, "est_l_omega");
    BC_BAD_CFG(cfg.est_l_omega = BC_R(600.0), EST_L_OMEGA, "est_l_omega");   /* dt K > 0.5 */
    BC_BAD_CFG(cfg.est_l_gate = BC_R(0.0), EST_L_GATE, "est_l_gate");
    BC_BAD_CFG(cfg.est_l_hold = BC_R(-0.01), EST_L_HOLD, "est_l_hold");
    BC_BAD_CFG(cfg.est_w_omega = BC_R(0.0), EST_W_OMEGA, "est_w_omega");
    BC_BAD_CFG(cfg.est_w_max = BC_R(-1.0), EST_W_MAX, "est_w_max");
    BC_BAD_CFG(cfg.est_w_gate = BC_R(0.0), EST_W_GATE, "est_w_gate");
    BC_BAD_CFG(cfg.est_w_gate_rec = BC_R(0.0), EST_W_GATE_REC, "est_w_gate_rec");
    BC_BAD_CFG(cfg.est_th_rate = BC_R(-1.0), EST_TH_RATE, "est_th_rate");
    BC_BAD_CFG(cfg.est_th_max = nan, EST_TH_MAX, "est_th_max");
    BC_BAD_CFG(cfg.est_k_rate = BC_R(2000.0), EST_K_RATE, "est_k_rate");   /* a = dt k > 1 */
    BC_BAD_CFG(cfg.est_qd_still = BC_R(0.0), EST_QD_STILL, "est_qd_still");
    BC_BAD_CFG(cfg.est_k_min = BC_R(0.0), EST_K_MIN, "est_k_min");
    BC_BAD_CFG(cfg.est_k_max = cfg.est_k_min, EST_K_MAX, "est_k_max");
    BC_BAD_CFG(cfg.mass_unc0 = BC_R(1.0), MASS_UNC0, "mass_unc0");
    BC_BAD_CFG(cfg.mass_unc_min = cfg.mass_unc0 + BC_R(0.01), MASS_UNC_MIN, "mass_unc_min");
    BC_BAD_CFG(cfg.mpc_k_tol = BC_R(-0.01), MPC_K_TOL, "mpc_k_tol");
    BC_BAD_CFG(cfg.est_z_omega = BC_R(0.0), EST_Z_OMEGA, "est_z_omega");
    BC_BAD_CFG(cfg.fz_noise = BC_R(1.0), FZ_NOISE, "fz_noise");
    BC_BAD_CFG(cfg.torque_unc = BC_R(-0.1), TORQUE_UNC, "torque_unc");
}

/* The closed loop has one MPC iteration cap, mpc_iters_tick, for warm and cold solves:
 * cfg.mpc.max_iter and max_iter_cold belong to bc_mpc_solve's direct callers and change
 * nothing here (the same torques, bit for bit, with both at 0 or at 1000). */
static void test_closed_loop_caps(void) {
    static bc_ctrl_cfg_t cfg2;
    static bc_ctrl_t ctrl2;
    bc_input_t in;
    bc_output_t o, o2;
    real_t q[3];
    uint32_t s;
    int k, v, same = 1, cold = 0;
    for (v = 0; v < 2; v++) {
        bc_ctrl_cfg_default(&cfg);
        cfg2 = cfg;
        cfg2.mpc.max_iter = cfg2.mpc.max_iter_cold = v ? 1000 : 0;
        BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
        q[0] -= BC_R(0.13);   /* a hard start: recovery, L_c bound widened, cold solves */
        BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
        BC_CHECK(bc_ctrl_init(&ctrl2, &cfg2) == BC_OK);
        for (s = 1u, k = 0; k < 60; k++, s++) {
            make_input(&in, s, q);
            bc_ctrl_step(&ctrl, &in, &o);
            bc_ctrl_step(&ctrl2, &in, &o2);
            same &= memcmp(o.tau, o2.tau, sizeof o.tau) == 0 && o.mpc_iters == o2.mpc_iters;
            cold += (o.mpc_flags & BC_MPC_F_COLD) != 0u;
            BC_CHECK(o.mpc_iters <= cfg.mpc_iters_tick);
        }
    }
    BC_CHECK(same);
    BC_CHECK(cold > 0);   /* the cold solves were among them */
}

/* A persistent input problem latches: reject_max - 1 bad samples in a row are held, the
 * reject_max-th latches FAULT with the bits of every reason in the streak (here NaN and
 * a duplicate); a good sample in between restarts the count; in STANDBY too. Reset clears. */
static void test_reject_streak(void) {
    bc_input_t in;
    bc_output_t o, held;
    real_t q[3];
    volatile real_t zero = BC_R(0.0);
    uint32_t s = 1u;
    int k, standby;
    for (standby = 0; standby <= 1; standby++) {
        bc_ctrl_cfg_default(&cfg);
        BC_CHECK(cfg.reject_max > 2);
        BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
        BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
        s = 1u;
        for (k = 0; k < 5; k++) {
            make_input(&in, s++, q); in.enable = !standby; in.qd[0] = BC_R(0.01);
            bc_ctrl_step(&ctrl, &in, &held);
        }
        BC_CHECK(held.mode == (standby ? BC_MODE_STANDBY : BC_MODE_BALANCE));
        /* reject_max - 1 bad, one good, reject_max - 1 bad: never latched */
        for (k = 0; k < 2 * cfg.reject_max - 1; k++) {
            make_input(&in, s, q); in.enable = !standby; in.qd[0] = BC_R(0.01);
            if (k == cfg.reject_max - 1) s++;                 /* the good one */
            else if (k % 2) in.seq = s - 1u;                  /* duplicate of the last */
            else in.q[2] = zero / zero;
            bc_ctrl_step(&ctrl, &in, &o);
            if (k == cfg.reject_max - 1) { held = o; continue; }
            BC_CHECK(o.faults == 0u && o.mode == held.mode && o.reject != BC_REJ_NONE);
            BC_CHECK(memcmp(o.tau, held.tau, sizeof o.tau) == 0);
        }
        /* one more makes reject_max in a row */
        make_input(&in, s, q); in.enable = !standby; in.q[2] = zero / zero;
        bc_ctrl_step(&ctrl, &in, &o);
        BC_CHECK(o.mode == BC_MODE_FAULT && o.faults == (BC_FAULT_INPUT | BC_FAULT_SEQ));
        BC_CHECK(torques_ok(&o));
        make_input(&in, s++, q);
        bc_ctrl_step(&ctrl, &in, &o);
        BC_CHECK(o.mode == BC_MODE_FAULT && o.reject == BC_REJ_NONE);   /* latched */
        bc_ctrl_reset(&ctrl);
        make_input(&in, s++, q);
        bc_ctrl_step(&ctrl, &in, &o);
        BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u && ctrl.isr.reject_streak == 0);
    }
    /* reject_max = 1: the first bad sample latches (the old behaviour, as a setting) */
    bc_ctrl_cfg_default(&cfg);
    cfg.reject_max = 1;
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    make_input(&in, 1u, q);
    bc_ctrl_step(&ctrl, &in, &o);
    make_input(&in, 2u, q); in.t_us = 1000u;
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_FAULT && o.faults == BC_FAULT_STALE && o.reject == BC_REJ_STALE);
}

/* The ID-QP dropping its foot rows counts toward the solver streak: with 5 N m of torque
 * and a 1 cm foot (friction 0.01) the tilted stance meets no foot row, every tick drops
 * them; solver_fail_max - 1 such ticks pass, the solver_fail_max-th latches SOLVER. */
static void test_drop_foot_fault(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3];
    uint32_t s;
    int drops = 0;
    bc_ctrl_cfg_default(&cfg);
    cfg.idqp.tau_max = BC_R(5.0);
    cfg.idqp.d_foot = cfg.idqp.mu = BC_R(0.01);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    q[0] -= BC_R(0.05);
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    for (s = 1u; s < (uint32_t)cfg.solver_fail_max; s++) {
        make_input(&in, s, q);
        bc_ctrl_step(&ctrl, &in, &o);
        drops += (o.idqp_flags & BC_IDQP_F_DROP_FOOT) != 0u;
        BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u);
    }
    BC_CHECK(drops == cfg.solver_fail_max - 1);
    make_input(&in, s, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK((o.idqp_flags & BC_IDQP_F_DROP_FOOT) && !(o.idqp_flags & BC_IDQP_F_FAILED));
    BC_CHECK(o.mode == BC_MODE_FAULT && o.faults == BC_FAULT_SOLVER && torques_ok(&o));
}

/* INIT is a controller without a valid configuration: bc_ctrl_init refuses cfg and leaves
 * cfg NULL, mode INIT; every step then outputs zero torque and rejects its input as
 * BC_REJ_UNCONFIGURED (counted), whatever the memory held before; reset keeps INIT; a
 * good init leaves INIT for STANDBY. */
static void test_init_unconfigured(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3];
    uint32_t k;
    bc_ctrl_cfg_default(&cfg);
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    cfg.idqp.w_du = BC_R(0.0);
    memset(&ctrl, 0xA5, sizeof ctrl);   /* whatever was there before */
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_ERR_CONFIG);
    BC_CHECK(ctrl.cfg == NULL && ctrl.isr.mode == BC_MODE_INIT);
    BC_CHECK(ctrl.cfg_field == BC_CFG_IDQP_W_DU);
    for (k = 0u; k < 4u; k++) {
        memset(&o, 0x5A, sizeof o);
        make_input(&in, k + 1u, q);
        if (k == 0u) bc_ctrl_step(&ctrl, &in, &o);
        else if (k == 1u) { bc_ctrl_fast_step(&ctrl, &in, &o); bc_ctrl_mpc_step(&ctrl); }
        else if (k == 2u) bc_ctrl_no_input(&ctrl, 100000u, &o);
        else { bc_ctrl_reset(&ctrl); bc_ctrl_step(&ctrl, &in, &o); }
        BC_CHECK(o.mode == BC_MODE_INIT && o.reject == BC_REJ_UNCONFIGURED && o.faults == 0u);
        BC_CHECK(o.tau[0] == BC_R(0.0) && o.tau[1] == BC_R(0.0) && o.tau[2] == BC_R(0.0));
        BC_CHECK(o.mpc_solved == 0 && o.plan[0] == BC_R(0.0) && o.foot_scale == BC_R(0.0));
        BC_CHECK(ctrl.isr.rejects[BC_REJ_UNCONFIGURED] == k + 1u && ctrl.isr.mode == BC_MODE_INIT);
    }
    BC_CHECK(strcmp(bc_reject_str(BC_REJ_UNCONFIGURED), "controller not configured") == 0);
    BC_CHECK(strcmp(bc_mode_str(o.mode), "INIT") == 0);
    cfg.idqp.w_du = BC_R(1e-4);
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK && ctrl.cfg == &cfg);
    BC_CHECK(ctrl.isr.mode == BC_MODE_STANDBY && ctrl.isr.rejects[BC_REJ_UNCONFIGURED] == 0u);
    make_input(&in, 1u, q); in.enable = 0;
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_STANDBY && o.reject == BC_REJ_NONE && torques_ok(&o));
}

/* The squat respects the input check's height limit: from h_ref = h_ref_min + 0.05 m a
 * held backward recovery (target h_ref - rec_dh_back, 0.25 m below h_ref_min) brings the
 * filtered height reference down to h_ref_min and no further. */
static void test_squat_h_ref_min(void) {
    bc_input_t in;
    bc_output_t o;
    real_t q[3], lo = BC_R(10.0);
    uint32_t s;
    int balance = 1;
    bc_ctrl_cfg_default(&cfg);
    cfg.est_w_max = BC_R(0.0);   /* no disturbance estimate: the held cp stays put */
    BC_CHECK(cfg.rec_dh_back > BC_R(0.1));
    BC_CHECK(bc_model_stance(&cfg.model, BC_R(0.9), q) == BC_OK);
    q[0] += BC_R(0.13);   /* COM behind the ankle: backward recovery, held */
    BC_CHECK(bc_ctrl_init(&ctrl, &cfg) == BC_OK);
    for (s = 1u; s <= 1500u; s++) {
        make_input(&in, s, q);
        in.h_ref = cfg.h_ref_min + BC_R(0.05);
        bc_ctrl_step(&ctrl, &in, &o);
        balance &= o.mode == BC_MODE_BALANCE;
        if (ctrl.isr.hf[0] < lo) lo = ctrl.isr.hf[0];
    }
    BC_CHECK(balance && ctrl.isr.recover == BC_R(1.0) && ctrl.isr.cp < BC_R(0.0));
    BC_CHECK(lo >= cfg.h_ref_min - BC_R(1e-4));              /* never below the limit */
    BC_CHECK(ctrl.isr.hf[0] < cfg.h_ref_min + BC_R(0.005));  /* and it got there */
}

const bc_test_case_t bc_tests_ctrl[] = {
    {"recovery_blend", test_recovery_blend}, {"recovery_squat", test_recovery_squat},
    {"recovery_rise", test_recovery_rise},
    {"mode_machine", test_mode_machine}, {"faults_config", test_faults_config},
    {"split_handoff", test_split_handoff}, {"mpc_ankle_bound_follows_load", test_mpc_ankle_bound_follows_load},
    {"mpc_l_filter", test_mpc_l_filter},
    {"cfg_validate", test_cfg_validate},
    {"closed_loop_caps", test_closed_loop_caps}, {"reject_streak", test_reject_streak},
    {"drop_foot_fault", test_drop_foot_fault}, {"init_unconfigured", test_init_unconfigured},
    {"squat_h_ref_min", test_squat_h_ref_min} };
const int bc_tests_ctrl_count = (int)(sizeof bc_tests_ctrl / sizeof bc_tests_ctrl[0]);
