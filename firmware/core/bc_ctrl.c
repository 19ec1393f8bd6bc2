#include <stddef.h>
#include "bc_ctrl.h"
#include "bc_marks.h"

#if defined(__GNUC__)
#define BC_BARRIER() __asm__ __volatile__("" ::: "memory")  /* single-core ordering */
#else
#define BC_BARRIER() ((void)0)
#endif

#define BC_PI_2 BC_R(1.5707963267948966)

const char *bc_reject_str(int r) {
    switch (r) {
    case BC_REJ_NONE: return "accepted";
    case BC_REJ_NONFINITE: return "NaN or Inf in input";
    case BC_REJ_RANGE: return "input out of range";
    case BC_REJ_SEQ: return "duplicate or out-of-order sequence";
    case BC_REJ_STALE: return "time stamp not advancing";
    case BC_REJ_UNCONFIGURED: return "controller not configured";
    default: return "unknown";
    }
}

const char *bc_mode_str(int m) {
    switch (m) {
    case BC_MODE_INIT: return "INIT";
    case BC_MODE_STANDBY: return "STANDBY";
    case BC_MODE_BALANCE: return "BALANCE";
    case BC_MODE_FAULT: return "FAULT";
    default: return "?";
    }
}

void bc_ctrl_cfg_default(bc_ctrl_cfg_t *c) {
    bc_model_default(&c->model);
    bc_mpc_cfg_default(&c->mpc);
    bc_idqp_cfg_default(&c->idqp);
    c->tick_us = 1000u;
    c->mpc_period_ticks = 1;
    c->mpc_iters_tick = 2;  /* real-time iteration; WCET = 2 x one iteration + rest */
    c->q_abs_max = BC_R(12.5);     /* the MIT position range */
    c->qd_abs_max = BC_R(65.0);    /* the MIT velocity range */
    c->h_ref_min = BC_R(0.6);       /* the deep squat of backward recovery reaches 0.9 - 0.3 m */
    c->h_ref_max = BC_R(1.05);
    c->th_ref_tol = BC_R(0.5);
    c->watchdog_us = 20000u;
    c->reject_max = 20;
    c->solver_fail_max = 20;
    c->sat_ticks_max = 300;
    c->fall_ticks_max = 50;
    /* Twice the foot's half-length. Measured (docs/firmware.md "Modes and faults"):
     * recovered runs never hold |cp| above 0.125 m for fall_ticks_max; falls pass 0.2 m on
     * their way to 1 m. */
    c->fall_cp_max = BC_R(0.2);
    c->kd_damp = BC_R(20.0);
    c->ref_omega = BC_R(6.0);      /* settles a step in about 1 s */
    c->ref_th_omega = BC_R(6.0);
    c->ref_acc_max = BC_R(2.0);
    c->ref_th_acc_max = BC_R(10.0);
    c->mpc_z_tol = BC_R(0.002);
    c->mpc_k_tol = BC_R(0.02);      /* k moves the ankle bound in 2 % steps: warm starts */
    c->rec_cp_lo = BC_R(0.06);
    c->rec_cp_hi = BC_R(0.09);
    c->rec_release_s = BC_R(0.5);
    c->rec_lc_max_fwd = BC_R(5.0);
    c->rec_lc_max_back = BC_R(3.5);
    c->rec_dh_back = BC_R(0.3);
    c->rec_dh_fwd = BC_R(0.16);
    c->rec_rise_v = BC_R(0.1);
    c->qd_lpf_hz = BC_R(100.0);
    /* rad/s. The MPC's L is the ALIP's prediction corrected toward the measured L: with
     * the measured L the MIT velocity LSB (about 1 kg m^2/s of L) moved the planned
     * ankle torque by 12 N m from tick to tick (99th percentile) and tipped robots
     * riding the toe; at 40 it moves by 0.7. */
    c->est_l_omega = BC_R(40.0);
    /* kg m^2/s: above the LSB's excursions; a push (0.8 a tick at 15 N s) passes it in
     * two ticks, and the MPC then takes the measured L for est_l_hold (s), the push's
     * force being what the prediction lacks. */
    c->est_l_gate = BC_R(1.5);
    c->est_l_hold = BC_R(0.05);
    c->est_w_omega = BC_R(4.0);      /* 0.5 s to settle the ALIP offset */
    /* kg m^2/s. Above the innovation a step of est_w_max leaves on its way in, est_w_max
     * / (e est_w_omega) = 3.7: at 1.5 a COM error over 37 mm never converged, each
     * innovation restarting the observer as if it were a push (a 10 N s push moves L
     * by about 12). The MIT velocity LSB moves L by about 1. */
    c->est_w_gate = BC_R(4.5);
    /* In recovery the model's L is off by its kinematic errors times large joint speeds,
     * which the observer would take for w: the tight gate restarts it instead (mismatch
     * tuning runs 100, 123 and 127 fell with 4.5 throughout). */
    c->est_w_gate_rec = BC_R(1.5);
    c->est_w_max = BC_R(40.0);       /* 10 cm of COM at m g: lengths and a 0.05 rad slope */
    c->est_th_rate = BC_R(1.5);
    c->est_th_max = BC_R(0.15);
    c->est_k_rate = BC_R(10.0);
    c->est_qd_still = BC_R(0.3);
    c->est_cp_still = BC_R(0.02);
    c->est_k_min = BC_R(0.6);
    c->est_k_max = BC_R(1.6);
    c->mass_unc0 = BC_R(0.1);        /* load prior: 0.2 cost RIST seed-1 run 68 */
    /* The normal force the load scale cannot see, for a robot seen to differ (scaled by
     * the evidence, like fz_noise): k matches the joints' torque load, and masses and
     * lengths trade against each other in it; measured on tuning draws (+-20 % mass,
     * +-10 % length) the real f_z is 0.88..1.07 of k m g at rest. Scaled by the load
     * scale's evidence |k - 1|/est_ev_k alone (docs/firmware.md "Foot margins"). */
    c->mass_unc_min = BC_R(0.03);
    c->est_z_omega = BC_R(60.0);     /* the prior's share is 10 % after 85 ms */
    c->fz_noise = BC_R(0.01);        /* both scaled by the evidence of model error */
    c->torque_unc = BC_R(0.02);
    c->est_ev_k = BC_R(0.1);
    c->est_ev_x = BC_R(0.02);
}

/* 1/(m z omega) of the problem (1/(kg m/s)): L / (m z omega) is the capture point's
 * offset from the COM (m). */
static real_t plan_cp_gain(const bc_mpc_prob_t *p) {
    return BC_R(1.0) / (p->alip.m * p->alip.z * p->alip.omega);
}

static void est_reset(bc_ctrl_t *c) {
    bc_isr_state_t *e = &c->isr;
    e->L_hat = e->L_f = e->w_hat = e->th_off = BC_R(0.0);
    e->k_load = BC_R(1.0);
    e->unc = c->cfg->mass_unc0;
    e->pz_hat = e->wz_hat = BC_R(0.0);
    e->est_t = BC_R(0.0);
    e->est_init = 0;
    e->l_hold = BC_R(0.0);
}

int bc_ctrl_init(bc_ctrl_t *c, const bc_ctrl_cfg_t *cfg) {
    int i, n;
    if (!c || !cfg) return BC_ERR_ARG;
    /* INIT, unconfigured (cfg NULL), until the end: a failure below leaves it so. */
    c->cfg = NULL;
    c->isr.mode = BC_MODE_INIT;
    c->isr.faults = 0u;
    for (i = 0; i < BC_REJ_N; i++) c->isr.rejects[i] = 0u;
    if (bc_ctrl_cfg_validate(cfg, &c->cfg_field) != BC_OK) return BC_ERR_CONFIG;
    c->cfg = cfg;
    c->isr.last_seq = 0u; c->isr.last_t_us = 0u;
    c->isr.have_input = 0;
    c->isr.have_qd = 0;
    for (i = 0; i < BC_NQ; i++) { c->isr.q[i] = BC_R(0.0); c->isr.qd[i] = BC_R(0.0); c->isr.tau[i] = BC_R(0.0); }
    c->isr.h_ref = BC_R(0.9);
    c->isr.th_ref = BC_PI_2;
    c->isr.recover = BC_R(0.0);
    c->isr.band = BC_R(0.0);
    c->isr.cp = BC_R(0.0);
    for (i = 0; i < 3; i++) { c->isr.hf[i] = BC_R(0.0); c->isr.tf[i] = BC_R(0.0); }
    c->isr.s[0] = c->isr.s[1] = BC_R(0.0);
    c->isr.tick_count = 0u;
    c->isr.fail_streak = c->isr.sat_streak = c->isr.fall_streak = 0;
    c->isr.reject_streak = 0; c->isr.reject_bits = 0u;
    est_reset(c);
    if (bc_mpc_setup(&cfg->mpc, bc_model_total_mass(&cfg->model), cfg->model.g, c->isr.h_ref,
                     &c->task.prob) != BC_OK) {
        c->cfg = NULL;   /* not reached: validation covers bc_mpc_setup's checks */
        return BC_ERR_CONFIG;
    }
    c->task.prob_h = c->isr.h_ref;
    c->task.prob_k = BC_R(1.0);
    c->task.lc_nom = c->task.prob.vmax[0];
    c->task.ws.valid = 0;
    /* Applied-input ring: one MPC window of solves, for the Delta-v cost. */
    n = (int)((cfg->mpc.dt * BC_R(1e6)) / ((real_t)cfg->tick_us * (real_t)cfg->mpc_period_ticks)
              + BC_R(0.5));
    if (n < 1) n = 1;
    if (n > BC_VHIST_MAX) { c->cfg = NULL; return BC_ERR_CONFIG; }   /* as above */
    c->task.vhist_len = n;
    c->task.vhist_pos = 0;
    for (i = 0; i < BC_VHIST_MAX; i++) c->task.vhist[i][0] = c->task.vhist[i][1] = BC_R(0.0);
    c->xfer.snap_seq = 0u;
    c->xfer.snap.valid = 0;
    for (i = 0; i < 2; i++) {
        c->xfer.plans[i].v0[0] = c->xfer.plans[i].v0[1] = c->xfer.plans[i].v1[0] = c->xfer.plans[i].v1[1] = BC_R(0.0);
        c->xfer.plans[i].code = BC_MPC_ZERO_COST; c->xfer.plans[i].iters = 0; c->xfer.plans[i].flags = 0u;
        c->xfer.plans[i].grad_norm = BC_R(0.0); c->xfer.plans[i].seq = 0u;
        c->xfer.plans[i].cp_gain = plan_cp_gain(&c->task.prob);
        c->xfer.plans[i].lc_max = c->task.prob.vmax[0];
    }
    c->xfer.plan_idx = 0;
    c->isr.id.flags = 0u; c->isr.id.iters = 0;
    c->isr.id.f[0] = c->isr.id.f[1] = BC_R(0.0);
    c->isr.mode = BC_MODE_STANDBY;
    return BC_OK;
}

/* A controller whose init failed (INIT, cfg NULL): zero torque (no limits or gains are
 * known; the drivers' own idle state), the input rejected and counted, no state. */
static void unconfigured(bc_ctrl_t *c, bc_output_t *out) {
    static const bc_output_t zero;
    *out = zero;
    out->mode = (int)BC_MODE_INIT;
    out->reject = BC_REJ_UNCONFIGURED;
    c->isr.rejects[BC_REJ_UNCONFIGURED]++;
}

void bc_ctrl_reset(bc_ctrl_t *c) {
    if (!c->cfg) return;   /* INIT stays INIT until an init succeeds */
    c->isr.faults = 0u;
    c->isr.fail_streak = c->isr.sat_streak = c->isr.fall_streak = 0;
    c->isr.reject_streak = 0; c->isr.reject_bits = 0u;
    c->task.ws.valid = 0;
    if (c->isr.mode == BC_MODE_FAULT) c->isr.mode = BC_MODE_STANDBY;
}

/* The foot in use (fraction of d_foot and mu): the CoP and friction limits hold for a real
 * normal force as low as the ID-QP's f_z times (1 - unc - ground force error - ev (noise +
 * unseen load)) and a motor torque as high as (1 + ev torque_unc). unc: the prior load
 * uncertainty, decaying as the vertical observer converges; the error is what that
 * observer finds, either sign; ev: the evidence that the robot is not the model, ev_k
 * the load scale's share of it. */
static real_t foot_scale(const bc_ctrl_t *c) {
    const bc_ctrl_cfg_t *cfg = c->cfg;
    const real_t mg0 = bc_model_total_mass(&cfg->model) * cfg->model.g;   /* model (N) */
    real_t lack = bc_fabs(c->isr.wz_hat) / (mg0 * c->isr.k_load);
    /* Evidence that the robot is not the model, 0..1: a load scale est_ev_k off 1 or a
     * COM error est_ev_x (m) found by the ALIP observer counts fully. The force-noise
     * and torque-constant allowances scale with it, so the model's own robot keeps the
     * whole foot and a robot that is seen to differ keeps a margin for what it may
     * differ in that no observer sees (its motors' torque constants). */
    const real_t ev_k = bc_fabs(c->isr.k_load - BC_R(1.0)) / cfg->est_ev_k;
    real_t ev = ev_k + bc_fabs(c->isr.w_hat) / (mg0 * cfg->est_ev_x);
    real_t f;
    ev = bc_clamp(ev, BC_R(0.0), BC_R(1.0));
    /* The unseen load goes with the load scale's own evidence only: a push moves w (and
     * so ev) on the model's own robot, not k. */
    f = (BC_R(1.0) - c->isr.unc - lack - ev * cfg->fz_noise
         - bc_min(BC_R(1.0), ev_k) * cfg->mass_unc_min) / (BC_R(1.0) + ev * cfg->torque_unc);
    return bc_clamp(f, BC_R(0.05), BC_R(1.0));
}

static void latch(bc_ctrl_t *c, unsigned fault) {
    c->isr.faults |= fault;
    c->isr.mode = BC_MODE_FAULT;
}

static int check_input(const bc_ctrl_t *c, const bc_input_t *in) {
    const bc_ctrl_cfg_t *cfg = c->cfg;
    int i;
    for (i = 0; i < BC_NQ; i++)
        if (!bc_isfinite(in->q[i]) || !bc_isfinite(in->qd[i])) return BC_REJ_NONFINITE;
    if (!bc_isfinite(in->h_ref) || !bc_isfinite(in->th_ref)) return BC_REJ_NONFINITE;
    for (i = 0; i < BC_NQ; i++)
        if (bc_fabs(in->q[i]) > cfg->q_abs_max || bc_fabs(in->qd[i]) > cfg->qd_abs_max)
            return BC_REJ_RANGE;
    if (in->h_ref < cfg->h_ref_min || in->h_ref > cfg->h_ref_max
        || bc_fabs(in->th_ref - BC_PI_2) > cfg->th_ref_tol)
        return BC_REJ_RANGE;
    if (c->isr.have_input) {
        /* Unsigned differences handle wrap-around; "ahead" means less than half range. */
        uint32_t ds = in->seq - c->isr.last_seq, dt = in->t_us - c->isr.last_t_us;
        if (ds == 0u || ds > 0x7FFFFFFFu) return BC_REJ_SEQ;
        if (dt == 0u || dt > 0x7FFFFFFFu) return BC_REJ_STALE;
    }
    return BC_REJ_NONE;
}

/* One step of the critically damped reference filter x_dd = w^2 (r - x) - 2 w x_d,
 * |x_dd| <= amax, semi-implicit Euler over dt (s). */
static void ref_filter(real_t f[3], real_t r, real_t w, real_t amax, real_t dt) {
    real_t a = bc_clamp(w * w * (r - f[0]) - BC_R(2.0) * w * f[1], -amax, amax);
    f[2] = a;
    f[1] += a * dt;
    f[0] += f[1] * dt;
}

static void damping(const bc_ctrl_t *c, real_t tau[BC_NQ]) {
    int i;
    for (i = 0; i < BC_NQ; i++) tau[i] = -c->cfg->kd_damp * c->isr.qd[i];
}

/* Clamp to the limits and replace anything non-finite by zero: the output guarantee. */
static void sanitize(const bc_ctrl_t *c, real_t tau[BC_NQ]) {
    int i;
    real_t lim = c->cfg->idqp.tau_max;
    for (i = 0; i < BC_NQ; i++) tau[i] = bc_isfinite(tau[i]) ? bc_clamp(tau[i], -lim, lim) : BC_R(0.0);
}

/* Smoothing factor of the velocity low-pass for one tick of dt (s); 1 = off. */
static real_t cfg_qd_alpha(const bc_ctrl_cfg_t *cfg, real_t dt) {
    real_t w = BC_R(6.283185307179586) * cfg->qd_lpf_hz * dt;
    return cfg->qd_lpf_hz > BC_R(0.0) ? w / (BC_R(1.0) + w) : BC_R(1.0);
}

/* The ALIP's x_c with the disturbance moved into it (m): L_dot = m g (x_c + w/(m g)) + u_a,
 * so the MPC's target x_c + w/(m g) = 0 is the steady state with zero ankle torque. */
static real_t alip_x(const bc_ctrl_t *c) {
    const bc_model_t *m = &c->cfg->model;
    return c->isr.s[0] + c->isr.w_hat / (bc_model_total_mass(m) * m->g);
}

/* One tick of the offset-free estimator (bc_ctrl_cfg_t est_*), after the kinematics.
 * Uses the torques commanded on the previous tick (c->isr.tau), the ones the joints
 * carried over the last period, and the ID-QP's ground force of that tick. Bounded: no
 * loop at all. */
static void offset_free(bc_ctrl_t *c, real_t dt) {
    const bc_ctrl_cfg_t *cfg = c->cfg;
    bc_isr_state_t *e = &c->isr;
    const real_t mt = bc_model_total_mass(&cfg->model), mg = mt * cfg->model.g;
    const real_t wo = cfg->est_w_omega, wz = cfg->est_z_omega;
    real_t err, km = e->k_load * mt, g, ldot;
    int impulse;
    if (!e->est_init || e->mode != BC_MODE_BALANCE) {
        /* Not balancing: hold the estimates, start the observers from the measurement. */
        e->L_hat = e->L_f = e->s[1];
        e->pz_hat = km * e->kin.comd[1];
        e->wz_hat = BC_R(0.0);
        e->est_t = BC_R(0.0);
        e->est_init = 1;
        return;
    }
    /* Vertical observer, both poles at -wz: the real vertical dynamics against the
     * ID-QP's ground force of the last tick, k m z_dd = f_z - k m g + w_z (momentum
     * k m z_d). w_z < 0: the joints carry more weight than k m. */
    err = km * e->kin.comd[1] - e->pz_hat;
    e->pz_hat += dt * (e->id.f[1] - km * cfg->model.g + e->wz_hat + BC_R(2.0) * wz * err);
    e->wz_hat = bc_clamp(e->wz_hat + dt * wz * wz * err, -km * cfg->model.g, km * cfg->model.g);
    /* Load scale: integrate that force until the vertical dynamics agree. At rest the
     * model's weight k m g is then what the joints carry, so the ID-QP's torques hold
     * the real robot and the height task has no steady error. Clamped (no wind-up). */
    e->k_load = bc_clamp(e->k_load - dt * cfg->est_k_rate * e->wz_hat / mg,
                         cfg->est_k_min, cfg->est_k_max);
    /* The prior's share of the load uncertainty decays as the observer's error does,
     * (1 + wz t) e^(-wz t); est_t stops at 10 s, where the share is 0. A slower decay
     * (15 rad/s) kept it for lighter robots whose f_z falls below the ID-QP's within
     * 40 ms, but cost the hardest nominal starts (docs/firmware.md "Foot margins"). */
    if (e->est_t < BC_R(10.0)) e->est_t += dt;
    g = wz * e->est_t;
    e->unc = cfg->mass_unc0 * (BC_R(1.0) + g) * bc_exp(-g);
    /* ALIP observer, both poles at -wo: L_hat' = m g x + u_a + w + 2 wo e, w' = wo^2 e,
     * u_a = -tau_ankle (the ALIP's input is about +y, the joint torque CCW). It runs in
     * recovery too (about the ankle the ALIP is exact for the real robot, so w is still
     * the model's error), except on an innovation above est_w_gate (blended to
     * est_w_gate_rec by the recovery): a jump of L that no moment of the model's size
     * explains is an impulse (a push), and the observer restarts from the measured L
     * instead of winding w up on it. */
    ldot = mg * e->s[0] - e->tau[0];   /* the model's L_dot without w (N m) */
    err = e->s[1] - e->L_hat;
    if (bc_fabs(err) > cfg->est_w_gate + e->recover * (cfg->est_w_gate_rec - cfg->est_w_gate)) {
        e->L_hat = e->s[1];
    } else {
        e->L_hat += dt * (ldot + e->w_hat + BC_R(2.0) * wo * err);
        e->w_hat = bc_clamp(e->w_hat + dt * wo * wo * err, -cfg->est_w_max, cfg->est_w_max);
    }
    /* The MPC's L: the same prediction (with this tick's w), corrected at est_l_omega;
     * an innovation above est_l_gate is an impulse, and the measured L is taken as it
     * is for est_l_hold, this tick included. est_l_omega = 0: always the measured L. */
    err = e->s[1] - e->L_f;
    impulse = bc_fabs(err) > cfg->est_l_gate;
    if (impulse) e->l_hold = cfg->est_l_hold;
    if (impulse || e->l_hold > BC_R(0.0) || cfg->est_l_omega <= BC_R(0.0)) {
        e->L_f = e->s[1];
        e->l_hold = bc_max(e->l_hold - dt, BC_R(0.0));
    } else {
        e->L_f += dt * (ldot + e->w_hat + cfg->est_l_omega * err);
    }
    /* Torso: only in quiet standing (capture point within est_cp_still of the ankle,
     * every |qd| < est_qd_still), where the commanded hip torque is the real torso's
     * gravity torque. tau_2 > 0 holds a torso leaning forward; its gravity stiffness
     * m_3 g l_3/2 (N m/rad) gives the angle. */
    if (bc_fabs(e->cp) >= cfg->est_cp_still || bc_fabs(e->qd[0]) >= cfg->est_qd_still
        || bc_fabs(e->qd[1]) >= cfg->est_qd_still || bc_fabs(e->qd[2]) >= cfg->est_qd_still)
        return;
    {
        real_t kth = cfg->model.mass[2] * cfg->model.g * BC_R(0.5) * cfg->model.len[2];
        e->th_off = bc_clamp(e->th_off + dt * cfg->est_th_rate * e->tau[2] / kth,
                             -cfg->est_th_max, cfg->est_th_max);
    }
}

/* Validation, mode transitions on input, estimator, snapshot publication. Returns 1
 * when a new valid sample was taken. */
static int estimate(bc_ctrl_t *c, const bc_input_t *in, bc_output_t *out) {
    int rej = check_input(c, in), i;
    uint32_t seq;
    const real_t dt = (real_t)c->cfg->tick_us * BC_R(1e-6);  /* tick (s) */
    out->reject = rej;
    if (rej != BC_REJ_NONE) {
        /* Counted, and no state changes: the tick holds as bc_ctrl_no_input does. Only a
         * streak latches: a sensor or link that keeps sending bad samples is lost input. */
        c->isr.rejects[rej]++;
        c->isr.reject_bits |= rej == BC_REJ_SEQ ? BC_FAULT_SEQ
                              : rej == BC_REJ_STALE ? BC_FAULT_STALE : BC_FAULT_INPUT;
        if (c->isr.reject_streak < c->cfg->reject_max) c->isr.reject_streak++;
        if (c->isr.reject_streak >= c->cfg->reject_max) latch(c, c->isr.reject_bits);
        return 0;
    }
    c->isr.reject_streak = 0;
    c->isr.reject_bits = 0u;
    BC_MARK(est_begin);
    c->isr.have_input = 1;
    c->isr.last_seq = in->seq;
    c->isr.last_t_us = in->t_us;
    {
        /* Velocity low-pass (first order, qd_lpf_hz): an encoder's velocity LSB (MIT:
         * 0.032 rad/s) flipping every tick would otherwise reach the torques through the
         * tasks' rate gains as 20-40 N m of chatter at the ankle. */
        real_t a = cfg_qd_alpha(c->cfg, dt);
        for (i = 0; i < BC_NQ; i++) {
            c->isr.q[i] = in->q[i];
            c->isr.qd[i] = c->isr.have_qd ? c->isr.qd[i] + a * (in->qd[i] - c->isr.qd[i])
                                          : in->qd[i];
        }
        c->isr.have_qd = 1;
    }
    c->isr.h_ref = in->h_ref;
    c->isr.th_ref = in->th_ref;
    bc_model_eval(&c->cfg->model, c->isr.q, c->isr.qd, &c->isr.kin);
    bc_alip_from_kin(&c->isr.kin, c->isr.s);
    {
        /* Capture point (m) against the recovery band; fast attack, slow release. */
        /* The gain comes with the plan: the MPC task owns the problem it was built from. */
        real_t cp = alip_x(c) + c->isr.s[1] * c->xfer.plans[c->xfer.plan_idx].cp_gain;
        real_t a = bc_clamp((bc_fabs(cp) - c->cfg->rec_cp_lo)
                            / (c->cfg->rec_cp_hi - c->cfg->rec_cp_lo), BC_R(0.0), BC_R(1.0));
        real_t fall = dt / c->cfg->rec_release_s;
        if (!bc_isfinite(a)) a = BC_R(0.0);
        c->isr.band = a;
        c->isr.recover = a > c->isr.recover - fall ? a : c->isr.recover - fall;
        c->isr.cp = bc_isfinite(cp) ? cp : BC_R(0.0);
    }
    offset_free(c, dt);
    if (c->isr.mode != BC_MODE_BALANCE) {
        /* (Re)start the filtered references from the measured posture. */
        c->isr.hf[0] = c->isr.kin.com[1]; c->isr.hf[1] = c->isr.kin.comd[1]; c->isr.hf[2] = BC_R(0.0);
        c->isr.tf[0] = c->isr.kin.th[2]; c->isr.tf[1] = c->isr.kin.thd[2]; c->isr.tf[2] = BC_R(0.0);
    } else {
        /* Backward recovery squats by recover * rec_dh_back, down to h_ref_min: the height
         * the input check accepts is the height the controller may ask for. */
        real_t squat = c->isr.cp < BC_R(0.0) ? c->isr.recover * c->cfg->rec_dh_back : BC_R(0.0);
        ref_filter(c->isr.hf, bc_max(c->isr.h_ref - squat, c->cfg->h_ref_min),
                   c->cfg->ref_omega, c->cfg->ref_acc_max, dt);
        ref_filter(c->isr.tf, c->isr.th_ref, c->cfg->ref_th_omega, c->cfg->ref_th_acc_max, dt);
        /* In recovery the torso yields: its reference is pulled to the measured one. */
        c->isr.tf[0] += c->isr.recover * (c->isr.kin.th[2] - c->isr.tf[0]);
        c->isr.tf[1] += c->isr.recover * (c->isr.kin.thd[2] - c->isr.tf[1]);
        c->isr.tf[2] -= c->isr.recover * c->isr.tf[2];
    }
    /* seqlock write: odd while the snapshot is inconsistent */
    seq = c->xfer.snap_seq;
    c->xfer.snap_seq = seq + 1u;
    BC_BARRIER();
    c->xfer.snap.s[0] = alip_x(c); c->xfer.snap.s[1] = c->isr.L_f;
    c->xfer.snap.h_ref = c->isr.hf[0];
    c->xfer.snap.recover = c->isr.recover;
    c->xfer.snap.cp = c->isr.cp;
    c->xfer.snap.k_load = c->isr.k_load;
    c->xfer.snap.valid = 1;
    BC_BARRIER();
    c->xfer.snap_seq = seq + 2u;
    BC_MARK(est_end);
    if (c->isr.mode == BC_MODE_STANDBY && in->enable) c->isr.mode = BC_MODE_BALANCE;
    else if (c->isr.mode == BC_MODE_BALANCE && !in->enable) c->isr.mode = BC_MODE_STANDBY;
    return 1;
}

void bc_ctrl_mpc_step(bc_ctrl_t *c) {
    const bc_ctrl_cfg_t *cfg = c->cfg;
    bc_snapshot_t snap;
    bc_plan_t *pl;
    int tries, ok = 0, warm, next;
    if (!cfg) return;
    for (tries = 0; tries < 4 && !ok; tries++) {
        uint32_t s1 = c->xfer.snap_seq;
        BC_BARRIER();
        snap = c->xfer.snap;
        BC_BARRIER();
        ok = (s1 & 1u) == 0u && s1 == c->xfer.snap_seq;
    }
    if (!ok || !snap.valid) return;
    BC_MARK(mpc_begin);
    if (bc_fabs(snap.h_ref - c->task.prob_h) > cfg->mpc_z_tol) {
        /* The height moved: rebuild the prediction (cheap: closed form). */
        if (bc_mpc_setup(&cfg->mpc, bc_model_total_mass(&cfg->model), cfg->model.g, snap.h_ref,
                         &c->task.prob) == BC_OK)
            c->task.prob_h = snap.h_ref;
        c->task.lc_nom = c->task.prob.vmax[0];
        c->task.prob_k = BC_R(1.0);
    }
    if (bc_fabs(snap.k_load - c->task.prob_k) > cfg->mpc_k_tol) {
        /* The ankle torque the foot holds at rest is k m g d_max, with the load the
         * vertical observer found: a heavier robot holds more than the model (a 0.07 m
         * real COM offset on a +25 % robot needed more than m g d_max to hold). */
        c->task.prob.vmax[1] = snap.k_load * bc_model_total_mass(&cfg->model) * cfg->model.g
                               * cfg->mpc.d_max;
        c->task.prob_k = snap.k_load;
    }
    /* Recovery widens the L_c bound (the ID-QP then realises L_c by the torso). A plan
     * outside the new bound makes the warm start infeasible: the solve starts cold. */
    {
        real_t wide = snap.cp > BC_R(0.0) ? cfg->rec_lc_max_fwd : cfg->rec_lc_max_back;
        c->task.prob.vmax[0] = snap.recover > BC_R(0.5) && wide > c->task.lc_nom ? wide : c->task.lc_nom;
    }
    warm = c->task.ws.valid;
    if (warm)
        bc_mpc_shift(&c->task.prob, &c->task.ws, (real_t)cfg->mpc_period_ticks * (real_t)cfg->tick_us
                                         / (cfg->mpc.dt * BC_R(1e6)));
    {
        /* v_prev: the input applied one window ago (oldest entry of the ring). */
        const real_t *vp = c->task.vhist[c->task.vhist_pos];
        bc_mpc_solve(&cfg->mpc, &c->task.prob, &c->task.ws, snap.s, vp, warm,
                     cfg->mpc_iters_tick, &c->task.res);  /* real-time iteration: bounded every tick */
    }
    /* Publish into the inactive buffer, then flip the index. */
    next = 1 - c->xfer.plan_idx;
    pl = &c->xfer.plans[next];
    pl->v0[0] = c->task.res.v0[0]; pl->v0[1] = c->task.res.v0[1];
    pl->v1[0] = c->task.res.v1[0]; pl->v1[1] = c->task.res.v1[1];
    pl->code = c->task.res.code; pl->iters = c->task.res.iters; pl->flags = c->task.res.flags;
    pl->grad_norm = c->task.res.grad_norm;
    pl->cp_gain = plan_cp_gain(&c->task.prob);
    pl->lc_max = c->task.prob.vmax[0];
    pl->seq = c->xfer.plans[c->xfer.plan_idx].seq + 1u;
    BC_BARRIER();
    c->xfer.plan_idx = next;
    c->task.vhist[c->task.vhist_pos][0] = c->task.res.v0[0];
    c->task.vhist[c->task.vhist_pos][1] = c->task.res.v0[1];
    c->task.vhist_pos = (c->task.vhist_pos + 1) % c->task.vhist_len;
    BC_MARK(mpc_end);
}

/* ID-QP with the published plan, safety checks, output. */
static void control(bc_ctrl_t *c, int fresh, uint32_t plan_seq_before, bc_output_t *out) {
    const bc_ctrl_cfg_t *cfg = c->cfg;
    const bc_plan_t *pl = &c->xfer.plans[c->xfer.plan_idx];
    real_t tau[BC_NQ];
    const real_t fs = foot_scale(c);  /* once a tick: the ID-QP's and the output's */
    int i;
    out->mpc_solved = pl->seq != plan_seq_before;
    out->mpc_code = pl->code;
    out->mpc_iters = pl->iters;
    out->mpc_flags = pl->flags;
    out->mpc_grad_norm = pl->grad_norm;
    out->plan[0] = pl->v0[0];
    out->plan[1] = pl->v0[1];
    if (c->isr.mode == BC_MODE_BALANCE && fresh) {
        bc_idqp_ref_t ref;
        /* Forward recovery: the knee push, continuous in the state: in proportion to the
         * forward COM speed (m/s) and to where the capture point is in the band now (not
         * the slowly released blend, so it cannot switch on when cp crosses zero). */
        real_t rise = cfg->rec_rise_v > BC_R(0.0)
            ? bc_clamp(c->isr.kin.comd[0] / cfg->rec_rise_v, BC_R(0.0), BC_R(1.0)) : BC_R(1.0);
        rise = c->isr.cp > BC_R(0.0) ? rise * c->isr.band * cfg->rec_dh_fwd : BC_R(0.0);
        ref.h_ref = c->isr.hf[0] + rise; ref.hd_ref = c->isr.hf[1]; ref.hdd_ref = c->isr.hf[2];
        ref.th_ref = c->isr.tf[0] + (BC_R(1.0) - c->isr.recover) * c->isr.th_off;
        ref.thd_ref = c->isr.tf[1]; ref.thdd_ref = c->isr.tf[2];
        ref.lc_ref = pl->v0[0];
        ref.lc_rate = (pl->v1[0] - pl->v0[0]) / cfg->mpc.dt;
        ref.ua_ref = pl->v0[1];
        for (i = 0; i < BC_NQ; i++) ref.u_prev[i] = c->isr.tau[i];
        ref.recover = c->isr.recover;
        ref.load_scale = c->isr.k_load;
        ref.foot_scale = fs;
        BC_MARK(idqp_begin);
        bc_idqp_solve(&cfg->idqp, &cfg->model, &c->isr.kin, c->isr.q, c->isr.qd, &ref, &c->isr.qp, &c->isr.id);
        BC_MARK(idqp_end);
        for (i = 0; i < BC_NQ; i++) tau[i] = c->isr.id.tau[i];
        /* Safety: solver streaks, joint limits, saturation, falling. */
        if (out->mpc_solved) {
            /* The foot rows dropped: no solution keeps the foot flat (its torques may tip
             * or slip it); one such tick is a transient, a streak a failure. */
            if (pl->code == BC_MPC_DIVERGED
                || (c->isr.id.flags & (BC_IDQP_F_FAILED | BC_IDQP_F_DROP_FOOT)))
                c->isr.fail_streak++;
            else c->isr.fail_streak = 0;
        }
        if (c->isr.fail_streak >= cfg->solver_fail_max) latch(c, BC_FAULT_SOLVER);
        for (i = 0; i < BC_NQ; i++)
            if (c->isr.q[i] <= cfg->idqp.q_min[i] || c->isr.q[i] >= cfg->idqp.q_max[i]) latch(c, BC_FAULT_JOINT);
        {
            int sat = 0;
            for (i = 0; i < BC_NQ; i++) sat |= bc_fabs(tau[i]) >= BC_R(0.999) * cfg->idqp.tau_max;
            c->isr.sat_streak = sat ? c->isr.sat_streak + 1 : 0;
            if (c->isr.sat_streak >= cfg->sat_ticks_max) latch(c, BC_FAULT_SATURATED);
        }
        c->isr.fall_streak = bc_fabs(c->isr.cp) > cfg->fall_cp_max ? c->isr.fall_streak + 1 : 0;
        if (c->isr.fall_streak >= cfg->fall_ticks_max) latch(c, BC_FAULT_FALLING);
        if (c->isr.mode == BC_MODE_FAULT) damping(c, tau);
    } else if (c->isr.mode == BC_MODE_BALANCE) {
        for (i = 0; i < BC_NQ; i++) tau[i] = c->isr.tau[i];  /* hold until the watchdog */
    } else {
        damping(c, tau);
    }
    sanitize(c, tau);
    for (i = 0; i < BC_NQ; i++) { c->isr.tau[i] = tau[i]; out->tau[i] = tau[i]; }
    out->mode = (int)c->isr.mode;
    out->faults = c->isr.faults;
    out->idqp_flags = c->isr.id.flags;
    out->idqp_iters = c->isr.id.iters;
    out->alip[0] = c->isr.s[0]; out->alip[1] = c->isr.s[1];
    out->com[0] = c->isr.kin.com[0]; out->com[1] = c->isr.kin.com[1];
    out->lc = c->isr.kin.lc;
    out->grf[0] = c->isr.id.f[0]; out->grf[1] = c->isr.id.f[1];
    out->est[0] = c->isr.w_hat; out->est[1] = c->isr.th_off;
    out->est[2] = c->isr.wz_hat; out->est[3] = c->isr.k_load;
    out->foot_scale = fs;
    c->isr.tick_count++;
}

void bc_ctrl_fast_step(bc_ctrl_t *c, const bc_input_t *in, bc_output_t *out) {
    uint32_t before;
    int fresh;
    if (!c->cfg) { unconfigured(c, out); return; }   /* before reading any plan */
    before = c->xfer.plans[c->xfer.plan_idx].seq;
    BC_MARK(tick_begin);
    fresh = estimate(c, in, out);
    control(c, fresh, before, out);
    BC_MARK(tick_end);
}

void bc_ctrl_step(bc_ctrl_t *c, const bc_input_t *in, bc_output_t *out) {
    uint32_t before;
    int fresh;
    if (!c->cfg) { unconfigured(c, out); return; }   /* before reading any plan */
    before = c->xfer.plans[c->xfer.plan_idx].seq;
    BC_MARK(tick_begin);
    fresh = estimate(c, in, out);
    if (fresh && c->isr.mode == BC_MODE_BALANCE
        && (c->isr.tick_count % (uint32_t)c->cfg->mpc_period_ticks == 0u || !c->task.ws.valid))
        bc_ctrl_mpc_step(c);
    control(c, fresh, before, out);
    BC_MARK(tick_end);
}

void bc_ctrl_no_input(bc_ctrl_t *c, uint32_t now_us, bc_output_t *out) {
    uint32_t before;
    if (!c->cfg) { unconfigured(c, out); return; }
    before = c->xfer.plans[c->xfer.plan_idx].seq;
    out->reject = BC_REJ_NONE;
    if (c->isr.have_input && now_us - c->isr.last_t_us > c->cfg->watchdog_us
        && c->isr.mode == BC_MODE_BALANCE)
        latch(c, BC_FAULT_WATCHDOG);
    control(c, 0, before, out);
}
