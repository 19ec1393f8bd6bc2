/* ALIP model predictive controller, SPEC section 4 and docs/mpc_cost.md.
 * Decision variables V = [v_0 .. v_{P-1}], v = [L_c, u_a]; states simulated (single
 * shooting). Newton steps are computed by a Riccati recursion on the stage-wise
 * structure, which for these linear dynamics is exactly the Cholesky solve of the
 * condensed Newton system -grad^2 f \ grad f, in O(P) time and memory. */
#ifndef BC_MPC_H
#define BC_MPC_H
#include "bc_types.h"
#include "bc_alip.h"

typedef enum { BC_CP_DCM = 0, BC_CP_SEED = 1 } bc_cp_form_t;
typedef enum { BC_SOLVER_NEWTON = 0, BC_SOLVER_NGD = 1 } bc_solver_t;

/* Seed break codes (outcomes, not errors). */
typedef enum {
    BC_MPC_DIVERGED = -2,  /* NaN/Inf met */
    BC_MPC_MAXITER = -1,   /* iteration cap */
    BC_MPC_ZERO_COST = 0,  /* f < eps_cost */
    BC_MPC_FOOC = 1,       /* ||grad f|| < eps_grad */
    BC_MPC_ZERO_CHANGE = 2 /* step norm < eps_step, or no decrease possible */
} bc_mpc_code_t;

/* Status flags of a solve. */
#define BC_MPC_F_RELAXED   1u  /* start outside the capture barrier: barrier relaxed */
#define BC_MPC_F_COLD      2u  /* warm start unusable: feedback-rollout start used */
#define BC_MPC_F_LEVENBERG 4u  /* Riccati pivot failed: Levenberg damping added */

typedef struct {
    int horizon;           /* P, 1..BC_P_MAX */
    real_t dt;             /* window (s), 0.05 */
    real_t w_s[BC_NS];     /* diag W_s: x_c (1/m^2), L */
    real_t w_d[BC_NV];     /* diag W_delta on input change */
    real_t w_v2;           /* input log-barrier weight */
    real_t w_cp;           /* capture log-barrier weight */
    real_t d_max;          /* half foot length (m) */
    real_t lc_max;         /* L_c bound (kg m^2/s); <= 0 derives it (bc_mpc_setup) */
    bc_cp_form_t cp_form;  /* capture barrier: DCM (default) or seed form */
    bc_disc_t disc;        /* ZOH (default) or modified Euler */
    bc_solver_t solver;    /* Newton (default) or gradient descent */
    /* Caps for bc_mpc_solve's direct callers (bench, Monte Carlo, tests), which pass one
     * as its max_iter; bc_mpc_solve reads neither, and the closed loop uses
     * bc_ctrl_cfg_t.mpc_iters_tick for warm and cold solves alike. */
    int max_iter;          /* iteration cap of a warm-started solve */
    int max_iter_cold;     /* iteration cap of a cold (feedback-rollout) solve */
    real_t eps_cost;       /* zero-cost break */
    real_t eps_grad;       /* FOOC break on ||grad f||_2 */
    real_t eps_step;       /* zero-change break on ||step||_2 */
    real_t ls_beta;        /* backtracking factor */
    real_t ls_c1;          /* Armijo constant */
    int ls_max;            /* backtracking trials at most, cold solve */
    int ls_max_warm;       /* backtracking trials at most, warm (per-tick) solve: the
                            * WCET bound is cap x (one Newton step + ls_max_warm costs) */
    real_t ftb_tau;        /* fraction to the boundary, < 1 */
    real_t ngd_alpha0;     /* NGD initial step */
    real_t lm_lambda;      /* Levenberg damping added on a failed pivot */
    real_t relax_margin;   /* relaxed barrier = max |y| / relax_margin, < 1 */
    real_t guess_clip;     /* feedback-rollout inputs clipped to +-guess_clip vmax */
} bc_mpc_cfg_t;

void bc_mpc_cfg_default(bc_mpc_cfg_t *c);
/* The seed's table 4.1 exactly, its capture form c = [0, 1] and modified Euler, for
 * reproducing its results. */
void bc_mpc_cfg_seed(bc_mpc_cfg_t *c);

/* Problem data, rebuilt when the height reference changes (bc_mpc_setup). */
typedef struct {
    bc_alip_t alip;
    real_t c[BC_NS];       /* capture direction c (y = c^T s) */
    real_t zeta;           /* capture bound on |y| */
    real_t vmax[BC_NV];    /* input bounds: L_c (kg m^2/s), u_a (N m) */
    real_t k_cp;           /* capture-point feedback of the cold-start rollout (1/s) */
    int horizon;
} bc_mpc_prob_t;

int bc_mpc_setup(const bc_mpc_cfg_t *cfg, real_t mass, real_t g, real_t z,
                 bc_mpc_prob_t *prob);

/* Solver memory: sized by BC_P_MAX; shapes are (P_MAX x 2) unless noted. */
typedef struct {
    real_t v[BC_P_MAX][BC_NV];      /* current iterate V */
    real_t s[BC_P_MAX + 1][BC_NS];  /* states s_0..s_P of V */
    real_t g[BC_P_MAX][BC_NV];      /* gradient of f */
    real_t dv[BC_P_MAX][BC_NV];     /* search direction */
    real_t ds[BC_P_MAX + 1][BC_NS]; /* state change along dv */
    real_t kfb[BC_P_MAX][BC_NV][4]; /* Riccati feedback on z = [ds, dv_prev] */
    real_t kff[BC_P_MAX][BC_NV];    /* Riccati feed-forward */
    real_t bs[BC_P_MAX + 1][2];     /* capture barrier at s_k: w_cp d/dy, w_cp d2/dy2 */
    real_t bv[BC_P_MAX][BC_NV][2];  /* input barriers at v_k: w_v2 d/dv, w_v2 d2/dv2 */
    real_t ib[BC_NV + 1];           /* 1/vmax_Lc, 1/vmax_ua, 1/zeta_eff in use */
    real_t zeta_eff;                /* capture bound in use (relaxed if flagged) */
    int valid;                      /* v holds a previous solution */
} bc_mpc_ws_t;

typedef struct {
    int code;          /* bc_mpc_code_t */
    int iters;         /* steps taken */
    unsigned flags;    /* BC_MPC_F_* */
    real_t cost;       /* f at the returned V */
    real_t grad_norm;  /* ||grad f||_2 at the returned V */
    real_t v0[BC_NV];  /* first input, to apply: [L_c, u_a] */
    real_t v1[BC_NV];  /* second input (for the planned rate) */
} bc_mpc_result_t;

/* Solve from state s0 with last applied input v_prev. warm != 0 reuses ws->v (already
 * shifted by the caller) when it is feasible; otherwise the feedback rollout is used. */
void bc_mpc_solve(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                  const real_t s0[BC_NS], const real_t v_prev[BC_NV], int warm,
                  int max_iter, bc_mpc_result_t *res);

/* Shift the previous plan forward by frac of a window (0..1), for warm starts. */
void bc_mpc_shift(const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws, real_t frac);

/* Fill ws->v with the feedback rollout from s0 (clipped inside the input barrier). */
void bc_mpc_guess(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                  const real_t s0[BC_NS]);

/* Cost f(V) (+inf, as BC_REAL_MAX, outside the barriers) with zeta = ws->zeta_eff;
 * also fills ws->s. V is (P x 2) row-major. */
real_t bc_mpc_cost(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                   const real_t s0[BC_NS], const real_t v_prev[BC_NV], const real_t *v);
/* The line search's cost f(ws->v + alpha ws->dv), from the states ws->s + alpha ws->ds
 * (no rollout). The same function as bc_mpc_cost: at alpha = 0, with ws->s the states
 * of ws->v, the two are equal to the bit. */
real_t bc_mpc_cost_along(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                         const real_t v_prev[BC_NV], real_t alpha);
/* Analytic gradient at V (P x 2) into grad (P x 2); V must be strictly feasible. Also
 * fills ws->s and the barrier derivatives ws->bs, ws->bv that bc_mpc_newton_dir uses. */
void bc_mpc_grad(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                 const real_t s0[BC_NS], const real_t v_prev[BC_NV], const real_t *v,
                 real_t *grad);
/* Analytic dense Hessian (2P x 2P, row-major, caller's memory) at V. For tests and
 * tools; the solver never forms it. */
void bc_mpc_hessian(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                    const real_t s0[BC_NS], const real_t *v, real_t *hess);
/* Newton direction at ws->v by the Riccati recursion into ws->dv (and the state change
 * into ws->ds); returns BC_OK or BC_ERR_NOT_PD. lambda >= 0 is Levenberg damping added to
 * the input curvature. ws->s and the barrier derivatives must be those of ws->v, as
 * bc_mpc_grad at ws->v leaves them (the solve always has them, so nothing is repeated). */
int bc_mpc_newton_dir(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *prob, bc_mpc_ws_t *ws,
                      const real_t v_prev[BC_NV], real_t lambda);
#endif
