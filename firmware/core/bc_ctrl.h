/* The controller runtime (SPEC section 6): one init, one 1 kHz step, in MCU-loop style.
 *
 *   joint state q -> ALIP state s -> MPC -> v = [L_c, u_a] -> ID-QP -> torques u
 *
 * Two ways to run it:
 *  - bc_ctrl_step(): everything in one call (estimator, MPC when due, ID-QP, safety).
 *  - split, for an RTOS or bare metal: bc_ctrl_fast_step() in the 1 kHz ISR (estimator,
 *    ID-QP with the latest plan, safety; bounded, never blocks) and bc_ctrl_mpc_step() in
 *    a background task. Hand-off, lock-free, single core:
 *      * ISR -> MPC: the ALIP state snapshot under a sequence counter (seqlock). The ISR
 *        writes (odd while writing); the MPC task re-reads until it sees the same even
 *        value before and after its copy (bounded retries, since an ISR write takes
 *        well under a tick).
 *      * MPC -> ISR: a double buffer of plans. The MPC writes the inactive buffer, then
 *        publishes it by storing its index (one aligned word); the ISR only ever reads
 *        the published buffer, and cannot be preempted by the MPC task while it does.
 * Modes: INIT -> STANDBY (damping) -> BALANCE -> FAULT. FAULT is latched (damping
 * torque) until bc_ctrl_reset(). INIT is a controller without a valid configuration
 * (bc_ctrl_init failed; cfg NULL): every step outputs zero torque and rejects its input
 * as BC_REJ_UNCONFIGURED, until an init succeeds. Whatever the input, every output
 * torque is finite and within +-tau_max. */
#ifndef BC_CTRL_H
#define BC_CTRL_H
#include "bc_types.h"
#include "bc_model.h"
#include "bc_alip.h"
#include "bc_mpc.h"
#include "bc_qp.h"
#include "bc_idqp.h"

typedef enum { BC_MODE_INIT = 0, BC_MODE_STANDBY = 1, BC_MODE_BALANCE = 2, BC_MODE_FAULT = 3 } bc_mode_t;

/* Latched fault bits. A rejected sample alone latches nothing (it is counted by reason and
 * held); reject_max of them in a row latch the bits of the reasons seen in the streak. */
#define BC_FAULT_INPUT     0x01u  /* NaN/Inf or out-of-range input, persistent */
#define BC_FAULT_SEQ       0x02u  /* duplicate or out-of-order sequence number, persistent */
#define BC_FAULT_STALE     0x04u  /* time stamp not advancing, persistent */
#define BC_FAULT_WATCHDOG  0x08u  /* no new input for longer than the watchdog */
/* a streak of MPC divergences or ID-QP failures, the foot rows dropped counting as one */
#define BC_FAULT_SOLVER    0x10u
#define BC_FAULT_JOINT     0x20u  /* a joint at its limit */
#define BC_FAULT_SATURATED 0x40u  /* torque saturated for too long */
#define BC_FAULT_FALLING   0x80u  /* capture point outside the foot for too long */

/* Why this tick's input was rejected (0 = accepted). */
typedef enum {
    BC_REJ_NONE = 0, BC_REJ_NONFINITE, BC_REJ_RANGE, BC_REJ_SEQ, BC_REJ_STALE,
    BC_REJ_UNCONFIGURED,     /* the controller's init failed (mode INIT): nothing runs */
    BC_REJ_N
} bc_reject_t;
const char *bc_reject_str(int r);
const char *bc_mode_str(int m);

typedef struct {
    bc_model_t model;
    bc_mpc_cfg_t mpc;
    bc_idqp_cfg_t idqp;
    uint32_t tick_us;        /* control period (us), 1000 */
    int mpc_period_ticks;    /* re-solve the MPC every N ticks (>= 1) */
    /* Newton/NGD steps per MPC solve, warm or cold (after a reset, BALANCE entry or an
     * infeasible warm start): the closed loop's only cap, 1..BC_CTRL_ITERS_MAX, so the
     * WCET is this times one iteration plus the rest. cfg.mpc.max_iter and
     * max_iter_cold are not read here (they are bc_mpc_solve's callers' caps). */
    int mpc_iters_tick;
    real_t q_abs_max;        /* |q| above this is out of range (rad) */
    real_t qd_abs_max;       /* |qd| above this is out of range (rad/s) */
    real_t h_ref_min, h_ref_max; /* accepted COM height references (m) */
    real_t th_ref_tol;       /* accepted |torso_ref - pi/2| (rad) */
    uint32_t watchdog_us;    /* longest time without a new input (us) */
    int reject_max;          /* consecutive rejected samples before FAULT (20: the watchdog's
                              * 20 ms at 1 kHz; a stream of bad samples is lost input) */
    int solver_fail_max;     /* consecutive failed solves before FAULT */
    int sat_ticks_max;       /* consecutive saturated ticks before FAULT */
    int fall_ticks_max;      /* consecutive ticks with the capture point out */
    real_t fall_cp_max;      /* |capture point| limit (m) */
    real_t kd_damp;          /* damping in STANDBY/FAULT (N m s/rad) */
    real_t ref_omega;        /* height reference filter bandwidth (rad/s), crit. damped */
    real_t ref_th_omega;     /* torso reference filter bandwidth (rad/s) */
    real_t ref_acc_max;      /* |h_dd| of the filtered height reference (m/s^2) */
    real_t ref_th_acc_max;   /* |th_dd| of the filtered torso reference (rad/s^2) */
    real_t mpc_z_tol;        /* rebuild the MPC prediction when z moves this far (m) */
    real_t mpc_k_tol;        /* and its ankle bound when the load scale moves this far */
    /* Recovery (hip strategy): with |capture point| from rec_cp_lo to rec_cp_hi (m) the
     * ID-QP blends from nominal to recovery weights (bc_idqp_cfg_t), and the torso
     * reference follows the measured torso, so it returns from wherever the recovery
     * left it. The blend falls back at most 1/rec_release_s per second. */
    real_t rec_cp_lo, rec_cp_hi;
    real_t rec_release_s;
    /* MPC L_c bound while the blend is above 1/2 (kg m^2/s), by the capture point's side:
     * forward (cp > 0) the torso pitches forward into hip flexion, which has 2.6 rad of
     * range at the nominal stance; backward only 1.4 rad of hip extension is left. */
    real_t rec_lc_max_fwd, rec_lc_max_back;
    /* Forward recovery with the COM moving forward raises the ID-QP's height target by
     * band * rec_dh_fwd (m), unfiltered (band: where cp is in the recovery band now, not
     * the slowly released blend), scaled by the COM velocity up to rec_rise_v (m/s): a
     * knee push whose extra f_z lets the toe take more torque (the CoP target is
     * relative to f_z, bc_idqp_cfg_t.ua_fz_rec). It fades as the COM stops, so the knee
     * is not left straight, which would block the bow. */
    real_t rec_dh_fwd, rec_rise_v;
    real_t rec_dh_back;      /* backward recovery lowers the height reference this far (m),
                              * never below h_ref_min */
    /* Offset-free estimation (docs/firmware.md "Model error"), in BALANCE only:
     *  - ALIP disturbance w (N m) in L_dot = m g x_c + u_a + w, by a Luenberger observer
     *    on the measured L with both poles at -est_w_omega (rad/s); the MPC then sees
     *    x_c + w/(m g): at rest it drives the commanded ankle torque, not the model's
     *    x_c, to zero, and zero ankle torque is the real COM over the ankle. Runs in
     *    recovery too; an innovation above est_w_gate is an impulse and restarts it.
     *  - the MPC's L: the ALIP's prediction with w, corrected toward the measured L at
     *    est_l_omega (the encoder's LSB does not reach the plan); an innovation above
     *    est_l_gate (a push) makes it the measured L for est_l_hold.
     *  - vertical observer (poles -est_z_omega): the real vertical dynamics against the
     *    ID-QP's ground force; the load scale k integrates the force it finds missing
     *    at est_k_rate (1/s), clamped to [est_k_min, est_k_max]; the ID-QP's dynamics
     *    and ground force use k m, so the height task has no steady error.
     *  - torso offset (rad): integrates the commanded hip torque over the torso's
     *    gravity stiffness at est_th_rate (1/s), in quiet standing only (|cp| <
     *    est_cp_still, |qd| < est_qd_still): zero hip torque is the real torso COM over the hip,
     *    upright along gravity whatever the model or the ground slope.
     *  - foot margins: the ID-QP's CoP and friction limits hold for a normal force as
     *    low as its prediction times 1 - (prior load uncertainty, mass_unc0 decaying as
     *    the vertical observer converges) - (the force error that observer finds, either sign) - ev
     *    fz_noise - ev_k mass_unc_min, and a motor torque as high as 1 + ev torque_unc;
     *    ev in [0, 1] is the evidence of model error (est_ev_k, est_ev_x), ev_k the load
     *    scale's share of it. */
    real_t qd_lpf_hz;                /* joint-velocity low-pass cut-off (Hz), 0 = off */
    real_t est_l_omega;              /* the MPC's L: model-predicted, corrected at this
                                      * rate (rad/s) toward the measured L; 0 = measured */
    real_t est_l_gate;               /* its innovation taken as an impulse (kg m^2/s) */
    real_t est_l_hold;               /* after which it is the measured L for this long (s) */
    real_t est_w_omega, est_w_max;   /* rad/s; |w| clamp (N m) */
    real_t est_w_gate;               /* innovation taken as an impulse (kg m^2/s) */
    real_t est_w_gate_rec;           /* the same in full recovery, blended by it */
    real_t est_th_rate, est_th_max;  /* 1/s; |offset| clamp (rad) */
    real_t est_qd_still;             /* |qd| below which the robot stands still (rad/s) */
    real_t est_cp_still;             /* and |capture point| below this (m) */
    real_t est_k_rate;               /* load-scale adaptation rate (1/s) */
    real_t est_k_min, est_k_max;     /* clamp of the load scale */
    real_t mass_unc0, mass_unc_min;  /* relative load uncertainty: prior; unseen, if it differs */
    real_t est_z_omega;              /* vertical ground-force observer poles (rad/s) */
    real_t est_ev_k, est_ev_x;       /* load-scale error, COM error (m) that are full
                                      * evidence of model error (foot margins) */
    real_t fz_noise;                 /* relative noise of the observed ground force */
    real_t torque_unc;               /* relative motor torque-constant uncertainty */
} bc_ctrl_cfg_t;

void bc_ctrl_cfg_default(bc_ctrl_cfg_t *c);

/* Caps of the loop counts that the WCET bound was measured with (docs/firmware.md,
 * "Settings"): a configuration beyond them does not validate. A build that raises one
 * must re-measure (make wcet). */
#ifndef BC_CTRL_ITERS_MAX
#define BC_CTRL_ITERS_MAX 2                /* mpc_iters_tick */
#endif
#ifndef BC_CTRL_LS_MAX
#define BC_CTRL_LS_MAX 12                  /* mpc.ls_max (a cold solve's line search) */
#endif
#ifndef BC_CTRL_LS_WARM_MAX
#define BC_CTRL_LS_WARM_MAX 4              /* mpc.ls_max_warm */
#endif
#ifndef BC_CTRL_QP_ITER_MAX
#define BC_CTRL_QP_ITER_MAX (2 * BC_QP_MMAX) /* idqp.max_iter */
#endif

/* The settings bc_ctrl_cfg_validate checks, each with its name for the report. */
#define BC_CFG_FIELDS(X) \
    X(NONE, "none") X(MODEL_LEN, "model.len") X(MODEL_MASS, "model.mass") \
    X(MODEL_INERTIA, "model.inertia") X(MODEL_G, "model.g") \
    X(MPC_HORIZON, "mpc.horizon") X(MPC_DT, "mpc.dt") X(MPC_W_S, "mpc.w_s") \
    X(MPC_W_D, "mpc.w_d") X(MPC_W_V2, "mpc.w_v2") X(MPC_W_CP, "mpc.w_cp") \
    X(MPC_D_MAX, "mpc.d_max") X(MPC_LC_MAX, "mpc.lc_max") X(MPC_CP_FORM, "mpc.cp_form") \
    X(MPC_DISC, "mpc.disc") X(MPC_SOLVER, "mpc.solver") X(MPC_EPS_COST, "mpc.eps_cost") \
    X(MPC_EPS_GRAD, "mpc.eps_grad") X(MPC_EPS_STEP, "mpc.eps_step") \
    X(MPC_LS_BETA, "mpc.ls_beta") X(MPC_LS_C1, "mpc.ls_c1") X(MPC_LS_MAX, "mpc.ls_max") \
    X(MPC_LS_MAX_WARM, "mpc.ls_max_warm") X(MPC_FTB_TAU, "mpc.ftb_tau") \
    X(MPC_NGD_ALPHA0, "mpc.ngd_alpha0") X(MPC_LM_LAMBDA, "mpc.lm_lambda") \
    X(MPC_RELAX_MARGIN, "mpc.relax_margin") X(MPC_GUESS_CLIP, "mpc.guess_clip") \
    X(IDQP_GAINS, "idqp.kp_h/kd_h/kp_t/kd_t/k_l") \
    X(IDQP_WEIGHTS, "idqp.w_h/w_t/w_l/w_ua/w_t_rec/w_l_rec/w_ua_rec") \
    X(IDQP_UA_FZ_REC, "idqp.ua_fz_rec") X(IDQP_W_DU, "idqp.w_du") \
    X(IDQP_TAU_MAX, "idqp.tau_max") X(IDQP_MU, "idqp.mu") X(IDQP_D_FOOT, "idqp.d_foot") \
    X(IDQP_FZ_MIN, "idqp.fz_min") X(IDQP_Q_LIMITS, "idqp.q_min/q_max") \
    X(IDQP_Q_MARGIN, "idqp.q_margin") X(IDQP_T_STOP, "idqp.t_stop") X(IDQP_JL_DAMP, "idqp.jl_damp") \
    X(IDQP_MAX_ITER, "idqp.max_iter") \
    X(TICK_US, "tick_us") X(MPC_PERIOD_TICKS, "mpc_period_ticks") \
    X(MPC_ITERS_TICK, "mpc_iters_tick") X(Q_ABS_MAX, "q_abs_max") \
    X(QD_ABS_MAX, "qd_abs_max") X(H_REF_MIN, "h_ref_min") X(H_REF_MAX, "h_ref_max") \
    X(TH_REF_TOL, "th_ref_tol") X(WATCHDOG_US, "watchdog_us") X(REJECT_MAX, "reject_max") \
    X(SOLVER_FAIL_MAX, "solver_fail_max") X(SAT_TICKS_MAX, "sat_ticks_max") \
    X(FALL_TICKS_MAX, "fall_ticks_max") X(FALL_CP_MAX, "fall_cp_max") \
    X(KD_DAMP, "kd_damp") X(REF_OMEGA, "ref_omega") X(REF_TH_OMEGA, "ref_th_omega") \
    X(REF_ACC_MAX, "ref_acc_max") X(REF_TH_ACC_MAX, "ref_th_acc_max") \
    X(MPC_Z_TOL, "mpc_z_tol") X(MPC_K_TOL, "mpc_k_tol") X(REC_CP_LO, "rec_cp_lo") X(REC_CP_HI, "rec_cp_hi") \
    X(REC_RELEASE_S, "rec_release_s") X(REC_LC_MAX_FWD, "rec_lc_max_fwd") \
    X(REC_LC_MAX_BACK, "rec_lc_max_back") X(REC_DH_FWD, "rec_dh_fwd") \
    X(REC_RISE_V, "rec_rise_v") X(REC_DH_BACK, "rec_dh_back") X(QD_LPF_HZ, "qd_lpf_hz") X(EST_L_OMEGA, "est_l_omega") X(EST_L_GATE, "est_l_gate") X(EST_L_HOLD, "est_l_hold") \
    X(EST_W_OMEGA, "est_w_omega") X(EST_W_MAX, "est_w_max") X(EST_W_GATE, "est_w_gate") X(EST_W_GATE_REC, "est_w_gate_rec") \
    X(EST_TH_RATE, "est_th_rate") X(EST_TH_MAX, "est_th_max") \
    X(EST_QD_STILL, "est_qd_still") X(EST_CP_STILL, "est_cp_still") X(EST_K_RATE, "est_k_rate") \
    X(EST_K_MIN, "est_k_min") X(EST_K_MAX, "est_k_max") X(MASS_UNC0, "mass_unc0") \
    X(MASS_UNC_MIN, "mass_unc_min") X(EST_Z_OMEGA, "est_z_omega") X(FZ_NOISE, "fz_noise") \
    X(EST_EV_K, "est_ev_k") X(EST_EV_X, "est_ev_x") \
    X(TORQUE_UNC, "torque_unc")
#define BC_CFG_ENUM_(id, name) BC_CFG_##id,
typedef enum { BC_CFG_FIELDS(BC_CFG_ENUM_) BC_CFG_N } bc_cfg_field_t;
#undef BC_CFG_ENUM_

/* Checks every setting that bounds a loop, divides or must keep a matrix definite against
 * its documented range (docs/firmware.md, "Settings"), in the spirit of OSQP's
 * validate_settings. Returns BC_OK, BC_ERR_ARG (cfg NULL) or BC_ERR_CONFIG with the first
 * bad field in *field (bc_cfg_field_t; field may be NULL). */
int bc_ctrl_cfg_validate(const bc_ctrl_cfg_t *cfg, int *field);
/* The name of a bc_cfg_field_t, as in the struct ("mpc.ls_max"); "?" outside the table. */
const char *bc_cfg_field_str(int field);

typedef struct {
    uint32_t seq;            /* +1 per new sample */
    uint32_t t_us;           /* sample time (us), wraps */
    real_t q[BC_NQ];         /* (3) joint angles (rad) */
    real_t qd[BC_NQ];        /* (3) joint velocities (rad/s) */
    real_t h_ref;            /* COM height reference (m) */
    real_t th_ref;           /* torso angle reference (rad), pi/2 upright */
    int enable;              /* nonzero requests BALANCE */
} bc_input_t;

typedef struct {
    real_t tau[BC_NQ];       /* (3) joint torques (N m), finite, |tau| <= tau_max */
    int mode;                /* bc_mode_t */
    unsigned faults;         /* latched BC_FAULT_* bits */
    int reject;              /* bc_reject_t of this tick's input */
    int mpc_solved;          /* an MPC solve ran in this tick */
    int mpc_code;            /* seed break code of the latest solve */
    int mpc_iters;
    unsigned mpc_flags;      /* BC_MPC_F_* */
    real_t mpc_grad_norm;
    unsigned idqp_flags;     /* BC_IDQP_F_* */
    int idqp_iters;
    real_t alip[BC_NS];      /* measured [x_c (m), L (kg m^2/s)] */
    real_t plan[BC_NV];      /* plan in use [L_c, u_a] */
    real_t com[2];           /* measured COM (x, z) (m) */
    real_t lc;               /* measured L_c (kg m^2/s) */
    real_t grf[2];           /* ground force predicted by the ID-QP (N) */
    real_t est[4];           /* estimator: w (N m), torso offset (rad), vertical force
                              * error w_z (N), load scale */
    real_t foot_scale;       /* fraction of the controller's foot and friction in use */
} bc_output_t;

/* ISR -> MPC: the estimator's ALIP state and what the MPC task needs of this tick. */
typedef struct { real_t s[BC_NS]; real_t h_ref; real_t recover; real_t cp; real_t k_load; int valid; } bc_snapshot_t;
/* MPC -> ISR: the plan, and the ALIP constants it was built with: cp_gain = 1/(m z omega)
 * (1/(kg m/s)) turns L into a capture-point offset, lc_max is the L_c bound in force. */
typedef struct { real_t v0[BC_NV]; real_t v1[BC_NV]; int code, iters; unsigned flags;
                 real_t grad_norm; real_t cp_gain; real_t lc_max; uint32_t seq; } bc_plan_t;

#define BC_VHIST_MAX 64      /* ring of applied inputs, one MPC window long */

/* Written only by the 1 kHz interrupt (bc_ctrl_fast_step, bc_ctrl_no_input). */
typedef struct {
    bc_mode_t mode;
    unsigned faults;
    uint32_t rejects[BC_REJ_N];      /* counts by reason */
    uint32_t last_seq, last_t_us;    /* of the last accepted sample */
    int have_input, have_qd;
    real_t q[BC_NQ], qd[BC_NQ];      /* last valid sample, qd low-passed (qd_lpf_hz) */
    real_t h_ref, th_ref;            /* references as received */
    /* Filtered references (2nd order, critically damped, acceleration-limited), restarted
     * from the measured height and torso angle every tick outside BALANCE: a step in
     * h_ref becomes a smooth move the foot can carry, instead of a z_dd demand beyond g. */
    real_t hf[3];                    /* height: value (m), rate (m/s), accel (m/s^2) */
    real_t tf[3];                    /* torso angle: rad, rad/s, rad/s^2 */
    real_t recover;          /* recovery blend in [0, 1] */
    real_t band;             /* where |cp| is in the recovery band now, [0, 1] */
    real_t cp;               /* capture point of the last sample (m) */
    bc_kin_t kin;
    real_t s[BC_NS];
    real_t tau[BC_NQ];               /* last output */
    uint32_t tick_count;              /* ticks since init, wraps (unsigned: defined) */
    int fail_streak, sat_streak, fall_streak;
    int reject_streak;               /* consecutive rejected samples, capped at reject_max */
    unsigned reject_bits;            /* BC_FAULT_* of the reasons in the streak */
    /* Offset-free estimator (bc_ctrl_cfg_t est_*). */
    real_t L_hat;                    /* observer's L (kg m^2/s) */
    real_t L_f;                      /* the MPC's L (kg m^2/s), est_l_omega */
    real_t l_hold;                   /* time left of taking the measured L (s) */
    real_t w_hat;                    /* ALIP moment disturbance (N m) */
    real_t th_off;                   /* torso reference offset (rad) */
    real_t k_load;                   /* load scale, real / model */
    real_t unc;                      /* prior load uncertainty left (relative) */
    real_t pz_hat, wz_hat;           /* vertical observer: momentum (N s), f_z error (N) */
    real_t est_t;                    /* time in BALANCE seen by it (s), capped */
    int est_init;                    /* the observer is started from the measured L */
    bc_qp_t qp;                      /* ID-QP workspace */
    bc_idqp_out_t id;
} bc_isr_state_t;

/* Written only by the background MPC task (bc_ctrl_mpc_step). */
typedef struct {
    bc_mpc_prob_t prob;
    real_t prob_h;                   /* height the problem was built for */
    real_t prob_k;                   /* load scale of its ankle-torque bound */
    real_t lc_nom;                   /* the MPC's nominal L_c bound (kg m^2/s) */
    bc_mpc_ws_t ws;
    bc_mpc_result_t res;
    real_t vhist[BC_VHIST_MAX][BC_NV];
    int vhist_len, vhist_pos;
} bc_task_state_t;

/* The hand-off: each field has one writer, named in the comment. */
typedef struct {
    volatile uint32_t snap_seq;      /* ISR: seqlock counter, odd while writing */
    bc_snapshot_t snap;              /* ISR */
    bc_plan_t plans[2];              /* MPC task: writes only plans[1 - plan_idx] */
    volatile int plan_idx;           /* MPC task: publishes by storing the index */
} bc_xfer_t;

/* bc_ctrl_init and bc_ctrl_reset write all three parts: call them with the interrupt
 * masked (or before it is enabled) and the MPC task not running. */
typedef struct {
    const bc_ctrl_cfg_t *cfg;
    int cfg_field;                   /* bc_cfg_field_t that failed validation, or NONE */
    bc_isr_state_t isr;
    bc_task_state_t task;
    bc_xfer_t xfer;
} bc_ctrl_t;

/* cfg must outlive ctrl (it may live in flash). Validates cfg first (bc_ctrl_cfg_validate,
 * the bad field in ctrl->cfg_field). Returns BC_OK, BC_ERR_ARG or BC_ERR_CONFIG; on
 * BC_ERR_CONFIG ctrl is left in INIT with cfg NULL (see the modes above). */
int bc_ctrl_init(bc_ctrl_t *ctrl, const bc_ctrl_cfg_t *cfg);
/* Whole tick: estimator, MPC when due, ID-QP, safety. */
void bc_ctrl_step(bc_ctrl_t *ctrl, const bc_input_t *in, bc_output_t *out);
/* Split form: ISR part and background part (see the hand-off above). */
void bc_ctrl_fast_step(bc_ctrl_t *ctrl, const bc_input_t *in, bc_output_t *out);
void bc_ctrl_mpc_step(bc_ctrl_t *ctrl);
/* A tick without a new sample (transport lost it): hold, count, watchdog. A rejected
 * sample in bc_ctrl_step / fast_step is handled alike: counted by reason, no state change,
 * the last torque held (damping outside BALANCE); reject_max in a row latch FAULT. */
void bc_ctrl_no_input(bc_ctrl_t *ctrl, uint32_t now_us, bc_output_t *out);
/* Clear latched faults (explicit operator action): FAULT -> STANDBY. */
void bc_ctrl_reset(bc_ctrl_t *ctrl);
#endif
