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
 * fault latched until reset; reset -> STANDBY -> BALANCE. */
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
    /* NaN: rejected, latched, torques finite */
    make_input(&in, s++, q); in.q[1] = zero / zero;
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_FAULT && (o.faults & BC_FAULT_INPUT) && o.reject == BC_REJ_NONFINITE);
    BC_CHECK(torques_ok(&o));
    BC_CHECK(ctrl.isr.rejects[BC_REJ_NONFINITE] == 1u);
    make_input(&in, s++, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_FAULT);   /* latched on good input */
    bc_ctrl_reset(&ctrl);
    BC_CHECK(ctrl.isr.mode == BC_MODE_STANDBY && ctrl.isr.faults == 0u);
    make_input(&in, s++, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_BALANCE && o.faults == 0u);
    /* out-of-order sequence */
    make_input(&in, s - 3u, q);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK(o.mode == BC_MODE_FAULT && (o.faults & BC_FAULT_SEQ) && o.reject == BC_REJ_SEQ);
    bc_ctrl_reset(&ctrl);
    /* stale time stamp: seq advances, time does not */
    make_input(&in, s++, q); in.t_us = ctrl.isr.last_t_us;
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK((o.faults & BC_FAULT_STALE) && o.reject == BC_REJ_STALE);
    bc_ctrl_reset(&ctrl);
    /* out of range */
    make_input(&in, s++, q); in.qd[0] = BC_R(1e6);
    bc_ctrl_step(&ctrl, &in, &o);
    BC_CHECK((o.faults & BC_FAULT_INPUT) && o.reject == BC_REJ_RANGE && torques_ok(&o));
    bc_ctrl_reset(&ctrl);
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

const bc_test_case_t bc_tests_ctrl[] = {
    {"recovery_blend", test_recovery_blend}, {"recovery_squat", test_recovery_squat},
    {"recovery_rise", test_recovery_rise},
    {"mode_machine", test_mode_machine}, {"faults_config", test_faults_config},
    {"split_handoff", test_split_handoff} };
const int bc_tests_ctrl_count = 6;
