/* Inverse dynamics as a small dense QP (SPEC section 5). Variables x = qdd (3); the TPM
 * is fully actuated, so the torques are u = D(q) qdd + H(q, qd).
 * Tasks (weighted least squares on task accelerations):
 *   COM height  z_dd      = hdd_ref + kp_h (h_ref - z) + kd_h (hd_ref - z_d)
 *   torso angle th3_dd    = thdd_ref + kp_t (th_ref - th3) + kd_t (thd_ref - th3_d)
 *   centroidal  Lc_dot    = k_l (Lc_mpc - Lc) + Lc_rate_mpc
 *   ankle       tau_ankle = -u_a_mpc     (u_a is about +y, tau is CCW)
 * plus w_du ||u - u_prev||^2 (no torque-magnitude term, so no steady-state bias).
 * Constraints (all linear in qdd): |u_i| <= tau_max; foot: f_z >= fz_min, |f_x| <= mu f_z,
 * |tau_ankle| <= d_foot f_z with f = m (Jc qdd + Jc_dot qd + g z); joint-limit avoidance
 * as acceleration bounds that stop each joint before its limit (jl_damp). */
#ifndef BC_IDQP_H
#define BC_IDQP_H
#include "bc_types.h"
#include "bc_model.h"
#include "bc_qp.h"

typedef struct {
    real_t kp_h, kd_h;      /* height task gains (1/s^2, 1/s) */
    real_t kp_t, kd_t;      /* torso task gains (1/s^2, 1/s) */
    real_t k_l;             /* L_c tracking gain (1/s) */
    real_t w_h, w_t, w_l, w_ua; /* task weights, nominal */
    /* Task weights in recovery (capture point near or past the toe/heel): the ankle
     * torque and the planned L_c come first and the torso yields (hip strategy). The
     * weights are blended by bc_idqp_ref_t.recover in [0, 1]. */
    real_t w_t_rec, w_l_rec, w_ua_rec;
    real_t ua_fz_rec;       /* 0..1: in recovery the ankle target scales with f_z / (m g) */
    real_t w_du;            /* torque-change weight (1/(N m)^2) */
    real_t tau_max;         /* torque limit (N m) */
    real_t mu;              /* friction used by the controller (below the real one) */
    real_t d_foot;          /* CoP half-length used by the controller (m) */
    real_t fz_min;          /* least normal force (N) */
    real_t q_min[BC_NQ], q_max[BC_NQ]; /* joint limits (rad) */
    real_t q_margin;        /* stop this far inside a limit (rad) */
    real_t t_stop;          /* look-ahead of the joint-limit bound (s) */
    /* c_i in q + c qd T + qdd T^2/2 (zeta = c/sqrt 2 held at the bound): 1 is the seed's
     * form; the hip's sqrt 2 approaches critically damped (its backward bow ran heavier
     * torsos into the stop), the knee keeps 1 (hard starts straighten it into the
     * margin and settle later if it is damped). */
    real_t jl_damp[BC_NQ];
    int max_iter;           /* QP iteration cap */
} bc_idqp_cfg_t;

void bc_idqp_cfg_default(bc_idqp_cfg_t *c);

typedef struct {
    real_t h_ref;           /* COM height reference (m) */
    real_t hd_ref, hdd_ref; /* its rate (m/s) and acceleration (m/s^2) */
    real_t th_ref;          /* torso absolute angle reference (rad) */
    real_t thd_ref, thdd_ref; /* its rate (rad/s) and acceleration (rad/s^2) */
    real_t lc_ref;          /* planned L_c (kg m^2/s) */
    real_t lc_rate;         /* planned dL_c/dt (kg m^2/s^2) */
    real_t ua_ref;          /* planned ankle torque about +y (N m) */
    real_t u_prev[BC_NQ];   /* torques of the previous tick (N m) */
    real_t recover;         /* 0 nominal weights .. 1 recovery weights */
    real_t load_scale;      /* real / model gravity load: D, H and f use k m (1 = model) */
    real_t foot_scale;      /* (0, 1]: d_foot and mu in use, from the load uncertainty */
} bc_idqp_ref_t;

/* Neutral references: nominal stance, no plan, model load, the whole foot. */
void bc_idqp_ref_default(bc_idqp_ref_t *r);

/* Which constraint groups the returned solution honours. */
#define BC_IDQP_F_DROP_JL   1u  /* joint-limit rows dropped (infeasible with them) */
#define BC_IDQP_F_DROP_FOOT 2u  /* foot rows dropped too */
#define BC_IDQP_F_FAILED    4u  /* QP failed: torques from the clamped unconstrained step */

typedef struct {
    real_t tau[BC_NQ];      /* joint torques, |tau| <= tau_max (N m) */
    real_t qdd[BC_NQ];      /* accelerations of the solution (rad/s^2) */
    real_t f[2];            /* predicted ground force (N) */
    int iters;              /* QP outer iterations (sum over retries) */
    unsigned flags;         /* BC_IDQP_F_* */
    int err;                /* last QP return code */
} bc_idqp_out_t;

/* Build and solve; qp is the caller's workspace (also left holding the last problem). */
void bc_idqp_solve(const bc_idqp_cfg_t *cfg, const bc_model_t *model, const bc_kin_t *kin,
                   const real_t q[BC_NQ], const real_t qd[BC_NQ], const bc_idqp_ref_t *ref,
                   bc_qp_t *qp, bc_idqp_out_t *out);
#endif
