#include "bc_mpc.h"
#include "bc_la.h"

void bc_mpc_cfg_default(bc_mpc_cfg_t *c) {
    c->horizon = BC_P_MAX < 20 ? BC_P_MAX : 20;
    c->dt = BC_R(0.05);
    /* Seed table 4.1 except the weight on L: with the seed's 10 the closed loop on the
     * TPM settles x_c with a 2.3 s time constant (measured; the ALIP cost trades
     * 2500 x^2 against 10 (m z xdot)^2), too slow for the 3 s / 5 mm RIST bar. 1 gives
     * about 0.5 s. bc_mpc_cfg_seed() restores the seed's values. */
    c->w_s[0] = BC_R(2500.0); c->w_s[1] = BC_R(1.0);
    c->w_d[0] = BC_R(100.0);  c->w_d[1] = BC_R(0.0);
    c->w_v2 = BC_R(1.0);
    c->w_cp = BC_R(100.0);
    c->d_max = BC_R(0.1);
    /* L_c bound: the nominal stance's centroidal inertia (4.0 kg m^2) times a 0.1 rad
     * body rotation over the 1 s horizon. A larger L_c held over the horizon is not
     * realisable with the torso held upright, and the ALIP would count on it. */
    c->lc_max = BC_R(0.4);
    c->cp_form = BC_CP_DCM;
    c->disc = BC_DISC_ZOH;
    c->solver = BC_SOLVER_NEWTON;
    c->max_iter = 10;
    c->max_iter_cold = 30;
    c->eps_cost = BC_R(1e-12);
    /* float32 cannot resolve gradients of a cost of O(1e3) much below 1e-3. */
    c->eps_grad = BC_REAL_IS_FLOAT ? BC_R(1e-2) : BC_R(1e-6);
    c->eps_step = BC_REAL_IS_FLOAT ? BC_R(1e-6) : BC_R(1e-10);
    c->ls_beta = BC_R(0.5);
    c->ls_c1 = BC_R(1e-4);
    c->ls_max = 12;  /* alpha down to 2^-11 of the first trial */
    c->ls_max_warm = 4;
    c->ftb_tau = BC_R(0.995);
    c->ngd_alpha0 = BC_R(1e-3);
    c->lm_lambda = BC_R(1e-3);
    c->relax_margin = BC_R(0.9);
    c->guess_clip = BC_R(0.95);
}

void bc_mpc_cfg_seed(bc_mpc_cfg_t *c) {
    bc_mpc_cfg_default(c);
    c->w_s[1] = BC_R(10.0);
    c->lc_max = BC_R(-1.0);   /* derived: zeta */
    c->cp_form = BC_CP_SEED;
    c->disc = BC_DISC_EULER;
}

int bc_mpc_setup(const bc_mpc_cfg_t *cfg, real_t mass, real_t g, real_t z,
                 bc_mpc_prob_t *p) {
    real_t mzw;
    if (cfg->horizon < 1 || cfg->horizon > BC_P_MAX) return BC_ERR_CONFIG;
    if (!(z > BC_R(0.2)) || !(z < BC_R(3.0)) || !(cfg->dt > BC_R(0.0))) return BC_ERR_CONFIG;
    if (!(cfg->ftb_tau > BC_R(0.0) && cfg->ftb_tau < BC_R(1.0))) return BC_ERR_CONFIG;
    bc_alip_discretize(mass, g, z, cfg->dt, cfg->disc, &p->alip);
    mzw = mass * z * p->alip.omega;
    /* zeta = m z w d_max: the DCM form c^T s = m z w (x_c + L/(m z w)) is m z w times
     * the capture point, kept inside the foot (the seed's m g d_max is a torque). */
    p->zeta = mzw * cfg->d_max;
    if (cfg->cp_form == BC_CP_SEED) { p->c[0] = BC_R(0.0); p->c[1] = BC_R(1.0); }
    else { p->c[0] = mzw; p->c[1] = BC_R(1.0); }
    /* u_a: the largest ankle torque the foot holds at rest. L_c: the centroidal momentum
     * that on its own shifts the capture point across the half foot (= zeta). */
    p->vmax[0] = cfg->lc_max > BC_R(0.0) ? cfg->lc_max : p->zeta;
    p->vmax[1] = mass * g * cfg->d_max;
    p->k_cp = BC_R(2.0) * p->alip.omega;  /* DCM closed loop y_dot = -w y */
    p->horizon = cfg->horizon;
    return BC_OK;
}

/* The per-term helpers below are always inlined: under -Os (the M4F build) GCC keeps them
 * out of line, and a call costs about 10 cycles, 60 to 80 times an evaluation. */
#if defined(__GNUC__)
#define BC_MPC_INLINE static inline __attribute__((always_inline))
#else
#define BC_MPC_INLINE static inline
#endif

/* The reciprocals of the barrier bounds, [1/vmax_Lc, 1/vmax_ua, 1/zeta_eff], set by every
 * public entry: the terms then multiply (a VDIV is 14 cycles on the M4F, a VMUL 1). */
static void set_bounds(const bc_mpc_prob_t *p, bc_mpc_ws_t *ws) {
    ws->ib[0] = BC_R(1.0) / p->vmax[0];
    ws->ib[1] = BC_R(1.0) / p->vmax[1];
    ws->ib[2] = BC_R(1.0) / ws->zeta_eff;
}

/* Barrier argument 1 - (y/b)^2 (ib = 1/b): the barrier is -log of it, > 0 inside |y| < b. */
BC_MPC_INLINE real_t bar_arg(real_t y, real_t ib) {
    real_t r = y * ib;
    return BC_R(1.0) - r * r;
}

/* w2/2 times the first two derivatives in y of -log(1 - (y/b)^2), into d[0], d[1], for
 * w2 = 2 w: w2 r / (b a) and w2 (1 + r^2) / (b a)^2 with r = y/b, a = 1 - r^2 (one
 * division); 0 outside |y| < b. */
BC_MPC_INLINE void bar_d(real_t y, real_t ib, real_t w2, real_t d[2]) {
    real_t r = y * ib, a = BC_R(1.0) - r * r, t;
    if (!(a > BC_R(0.0))) { d[0] = d[1] = BC_R(0.0); return; }
    t = ib / a;
    d[0] = w2 * r * t;
    d[1] = w2 * (BC_R(1.0) + r * r) * t * t;
}

/* Sum of -log(a_i) over barrier arguments, taken as -log of their product: one log for a
 * whole horizon instead of one per term (each a VDIV and about 25 instructions). The
 * product is kept as a mantissa m in [1, 2) and a power of two e, so it cannot underflow.
 * A factor may be the product of two arguments: 1 - r^2 is 0 or at least 2^-24 in float
 * (2^-53 in double), so two of them times m stay normal. Factors are floored at 1e-30, as
 * bc_log_fast floors its input (a defence only: inside the barrier it is never reached). */
typedef struct { real_t m; int32_t e; } logsum_t;

BC_MPC_INLINE void logsum_mul(logsum_t *l, real_t a) {
#if BC_REAL_IS_FLOAT
    union { float f; uint32_t u; } b;
    b.f = l->m * (a > BC_R(1e-30) ? a : BC_R(1e-30));
    l->e += (int32_t)(b.u >> 23) - 127;
    b.u = (b.u & 0x007FFFFFu) | 0x3F800000u;
#else
    union { double f; uint64_t u; } b;
    b.f = l->m * (a > BC_R(1e-30) ? a : BC_R(1e-30));
    l->e += (int32_t)(b.u >> 52) - 1023;
    b.u = (b.u & 0x000FFFFFFFFFFFFFull) | 0x3FF0000000000000ull;
#endif
    l->m = b.f;
}

static inline real_t logsum_value(const logsum_t *l) {
    return -(bc_log_fast(l->m) + (real_t)l->e * BC_R(0.69314718055994531));
}

static void rollout(const bc_mpc_prob_t *p, const real_t s0[BC_NS], const real_t *v,
                    real_t (*s)[BC_NS]) {
    bc_alip_rollout(&p->alip, s0, v, p->horizon, s);
}

/* The cost, its one definition: f(V + alpha dV) with the states s + alpha ds (ws->s,
 * ws->ds; the dynamics are linear, so a trial point needs no rollout). dv = 0: f(V)
 * itself from ws->s (then V + 0 V = V exactly). BC_REAL_MAX outside a barrier. Needs
 * set_bounds. */
static real_t cost_at(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, const bc_mpc_ws_t *ws,
                      const real_t v_prev[BC_NV], const real_t *v, const real_t *dv,
                      real_t alpha) {
    const real_t (*s)[BC_NS] = ws->s, (*ds)[BC_NS] = ws->ds;
    const real_t wd0 = cfg->w_d[0], wd1 = cfg->w_d[1], ws0 = cfg->w_s[0], ws1 = cfg->w_s[1];
    const real_t c0 = p->c[0], c1 = p->c[1], ib0 = ws->ib[0], ib1 = ws->ib[1];
    const real_t ibc = ws->ib[2];
    real_t f = BC_R(0.0), amin = BC_R(1.0), vp0 = v_prev[0], vp1 = v_prev[1];
    logsum_t lv = { BC_R(1.0), 0 }, lc = { BC_R(1.0), 0 };
    int k, n = p->horizon;
    if (!dv) { dv = v; ds = s; alpha = BC_R(0.0); }
    for (k = 0; k < n; k++) {
        real_t v0 = v[2 * k] + alpha * dv[2 * k], v1 = v[2 * k + 1] + alpha * dv[2 * k + 1];
        real_t x = s[k + 1][0] + alpha * ds[k + 1][0], l = s[k + 1][1] + alpha * ds[k + 1][1];
        real_t a0 = bar_arg(v0, ib0), a1 = bar_arg(v1, ib1), ac = bar_arg(c0 * x + c1 * l, ibc);
        f += wd0 * (v0 - vp0) * (v0 - vp0) + wd1 * (v1 - vp1) * (v1 - vp1)
           + ws0 * x * x + ws1 * l * l;
        amin = bc_min(amin, bc_min(ac, bc_min(a0, a1)));
        logsum_mul(&lv, a0 * a1);
        logsum_mul(&lc, ac);
        vp0 = v0; vp1 = v1;
    }
    /* NaN anywhere makes f NaN through the quadratic terms. */
    if (!(amin > BC_R(0.0))) return BC_REAL_MAX;
    f += cfg->w_v2 * logsum_value(&lv) + cfg->w_cp * logsum_value(&lc);
    return bc_isfinite(f) ? f : BC_REAL_MAX;
}

real_t bc_mpc_cost(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                   const real_t s0[BC_NS], const real_t v_prev[BC_NV], const real_t *v) {
    set_bounds(p, ws);
    rollout(p, s0, v, ws->s);
    return cost_at(cfg, p, ws, v_prev, v, 0, BC_R(0.0));
}

real_t bc_mpc_cost_along(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                         const real_t v_prev[BC_NV], real_t alpha) {
    set_bounds(p, ws);
    return cost_at(cfg, p, ws, v_prev, &ws->v[0][0], &ws->dv[0][0], alpha);
}

/* Stage derivatives of the state cost at s_k from its capture-barrier derivatives
 * b = [w_cp d/dy, w_cp d2/dy2]: gradient qs (2) and the barrier curvature h (times c c^T). */
BC_MPC_INLINE void state_derivs(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p,
                                const real_t s[BC_NS], const real_t b[2], real_t qs[BC_NS],
                                real_t *h) {
    qs[0] = BC_R(2.0) * cfg->w_s[0] * s[0] + b[0] * p->c[0];
    qs[1] = BC_R(2.0) * cfg->w_s[1] * s[1] + b[0] * p->c[1];
    *h = b[1];
}

void bc_mpc_grad(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                 const real_t s0[BC_NS], const real_t v_prev[BC_NV], const real_t *v,
                 real_t *grad) {
    /* Constants in locals: the stores into ws (real_t, like them) could alias them, and
     * each would be loaded again after every store. */
    const bc_alip_t *a = &p->alip;
    const real_t a00 = a->ad[0][0], a01 = a->ad[0][1], a10 = a->ad[1][0], a11 = a->ad[1][1];
    const real_t b00 = a->bd[0][0], b01 = a->bd[0][1], b10 = a->bd[1][0], b11 = a->bd[1][1];
    const real_t c0 = p->c[0], c1 = p->c[1];
    const real_t ws0 = BC_R(2.0) * cfg->w_s[0], ws1 = BC_R(2.0) * cfg->w_s[1];
    const real_t wd0 = BC_R(2.0) * cfg->w_d[0], wd1 = BC_R(2.0) * cfg->w_d[1];
    const real_t wcp = BC_R(2.0) * cfg->w_cp, wv2 = BC_R(2.0) * cfg->w_v2;
    real_t ib0, ib1, ibc;
    /* lam: adjoint d f / d s_{k+1}; dn: 2 W_delta (v_{k+1} - v_k), 0 past the horizon */
    real_t lam0 = BC_R(0.0), lam1 = BC_R(0.0), dn0 = BC_R(0.0), dn1 = BC_R(0.0);
    int k, n = p->horizon;
    set_bounds(p, ws);
    ib0 = ws->ib[0]; ib1 = ws->ib[1]; ibc = ws->ib[2];
    rollout(p, s0, v, ws->s);
    for (k = n - 1; k >= 0; k--) {
        const real_t *sk = ws->s[k + 1], *vp = k == 0 ? v_prev : &v[2 * (k - 1)];
        const real_t v0 = v[2 * k], v1 = v[2 * k + 1];
        real_t *bs = ws->bs[k + 1], (*bv)[2] = ws->bv[k];
        real_t dc0, dc1, l0;
        /* Barrier derivatives at V, kept for the Newton step (bc_mpc_newton_dir). */
        bar_d(c0 * sk[0] + c1 * sk[1], ibc, wcp, bs);
        bar_d(v0, ib0, wv2, bv[0]);
        bar_d(v1, ib1, wv2, bv[1]);
        lam0 += ws0 * sk[0] + bs[0] * c0;
        lam1 += ws1 * sk[1] + bs[0] * c1;
        dc0 = wd0 * (v0 - vp[0]);
        dc1 = wd1 * (v1 - vp[1]);
        grad[2 * k] = b00 * lam0 + b10 * lam1 + bv[0][0] + dc0 - dn0;
        grad[2 * k + 1] = b01 * lam0 + b11 * lam1 + bv[1][0] + dc1 - dn1;
        dn0 = dc0; dn1 = dc1;
        /* lam_k = q_k + A^T lam_{k+1}, ready for the next (earlier) stage. */
        l0 = a00 * lam0 + a10 * lam1;
        lam1 = a01 * lam0 + a11 * lam1;
        lam0 = l0;
    }
}

void bc_mpc_hessian(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                    const real_t s0[BC_NS], const real_t *v, real_t *hess) {
    const bc_alip_t *a = &p->alip;
    int n = p->horizon, nv = 2 * n, j, l, k, i, r, c;
    set_bounds(p, ws);
    rollout(p, s0, v, ws->s);
    for (k = 1; k <= n; k++)
        bar_d(p->c[0] * ws->s[k][0] + p->c[1] * ws->s[k][1], ws->ib[2], BC_R(2.0) * cfg->w_cp,
              ws->bs[k]);
    for (r = 0; r < nv * nv; r++) hess[r] = BC_R(0.0);
    for (j = 0; j < n; j++) {
        for (l = 0; l < n; l++) {
            /* sum_{k > max(j,l)} Phi_kj^T Q_k Phi_kl, Phi_kj = A^(k-1-j) B. */
            real_t pj[2][2], pl[2][2], t[2][2];
            int k0 = (j > l ? j : l) + 1;
            for (r = 0; r < 2; r++) for (c = 0; c < 2; c++) { pj[r][c] = a->bd[r][c]; pl[r][c] = a->bd[r][c]; }
            for (k = j + 1; k < k0; k++) {
                for (c = 0; c < 2; c++) { t[0][c] = a->ad[0][0] * pj[0][c] + a->ad[0][1] * pj[1][c];
                                          t[1][c] = a->ad[1][0] * pj[0][c] + a->ad[1][1] * pj[1][c]; }
                for (r = 0; r < 2; r++) for (c = 0; c < 2; c++) pj[r][c] = t[r][c];
            }
            for (k = l + 1; k < k0; k++) {
                for (c = 0; c < 2; c++) { t[0][c] = a->ad[0][0] * pl[0][c] + a->ad[0][1] * pl[1][c];
                                          t[1][c] = a->ad[1][0] * pl[0][c] + a->ad[1][1] * pl[1][c]; }
                for (r = 0; r < 2; r++) for (c = 0; c < 2; c++) pl[r][c] = t[r][c];
            }
            for (k = k0; k <= n; k++) {
                real_t qs[BC_NS], h, q[2][2];
                state_derivs(cfg, p, ws->s[k], ws->bs[k], qs, &h);
                for (r = 0; r < 2; r++)
                    for (c = 0; c < 2; c++)
                        q[r][c] = (r == c ? BC_R(2.0) * cfg->w_s[r] : BC_R(0.0)) + h * p->c[r] * p->c[c];
                for (r = 0; r < 2; r++)
                    for (c = 0; c < 2; c++) {
                        real_t sum = BC_R(0.0);
                        int x, y;
                        for (x = 0; x < 2; x++) for (y = 0; y < 2; y++) sum += pj[x][r] * q[x][y] * pl[y][c];
                        hess[(2 * j + r) * nv + 2 * l + c] += sum;
                    }
                for (c = 0; c < 2; c++) { t[0][c] = a->ad[0][0] * pj[0][c] + a->ad[0][1] * pj[1][c];
                                          t[1][c] = a->ad[1][0] * pj[0][c] + a->ad[1][1] * pj[1][c]; }
                for (r = 0; r < 2; r++) for (c = 0; c < 2; c++) pj[r][c] = t[r][c];
                for (c = 0; c < 2; c++) { t[0][c] = a->ad[0][0] * pl[0][c] + a->ad[0][1] * pl[1][c];
                                          t[1][c] = a->ad[1][0] * pl[0][c] + a->ad[1][1] * pl[1][c]; }
                for (r = 0; r < 2; r++) for (c = 0; c < 2; c++) pl[r][c] = t[r][c];
            }
        }
    }
    for (k = 0; k < n; k++) {
        for (i = 0; i < BC_NV; i++) {
            real_t b[2];
            int d = 2 * k + i;
            bar_d(v[d], ws->ib[i], BC_R(2.0) * cfg->w_v2, b);
            hess[d * nv + d] += b[1] + BC_R(2.0) * cfg->w_d[i];
            if (k + 1 < n) {
                hess[d * nv + d] += BC_R(2.0) * cfg->w_d[i];
                hess[d * nv + d + 2] -= BC_R(2.0) * cfg->w_d[i];
                hess[(d + 2) * nv + d] -= BC_R(2.0) * cfg->w_d[i];
            }
        }
    }
}

int bc_mpc_newton_dir(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                      const real_t v_prev[BC_NV], real_t lambda) {
    /* Riccati recursion on z_k = [ds_k, dv_{k-1}] with value 1/2 z^T P z + p^T z,
     * P = [[Pss, Psw], [Psw^T, Pww]]. With Quu = L L^T (2x2 Cholesky), Y = L^-1 Quz_s,
     * Yw = L^-1 (2 Wd), yq = L^-1 qu, the update is symmetric by construction:
     *   Pss <- Qzz_ss - Y^T Y,  Psw <- Y^T Yw,  Pww <- 2 Wd - Yw^T Yw,
     *   ps  <- qz_s - Y^T yq,   pw  <- -g_delta + Yw^T yq,
     *   K = -L^-T [Y | -Yw],    kff = -L^-T yq.
     * Scalars throughout (Pss = [[p00, p01], [p01, p11]], Psw = [[w00, w01], [w10, w11]],
     * Pww = [[q00, q01], [q01, q11]]): in registers, and no store into ws can alias them. */
    const bc_alip_t *al = &p->alip;
    const real_t a00 = al->ad[0][0], a01 = al->ad[0][1], a10 = al->ad[1][0], a11 = al->ad[1][1];
    const real_t b00 = al->bd[0][0], b01 = al->bd[0][1], b10 = al->bd[1][0], b11 = al->bd[1][1];
    const real_t c0 = p->c[0], c1 = p->c[1];
    const real_t wd0 = BC_R(2.0) * cfg->w_d[0], wd1 = BC_R(2.0) * cfg->w_d[1];
    const real_t ws0 = BC_R(2.0) * cfg->w_s[0], ws1 = BC_R(2.0) * cfg->w_s[1];
    real_t p00, p01, p11, w00 = BC_R(0.0), w01 = BC_R(0.0), w10 = BC_R(0.0), w11 = BC_R(0.0);
    real_t q00 = BC_R(0.0), q01 = BC_R(0.0), q11 = BC_R(0.0), ps0, ps1;
    real_t pw0 = BC_R(0.0), pw1 = BC_R(0.0);
    int n = p->horizon, k;
    {
        const real_t *b = ws->bs[n], *sn = ws->s[n];
        p00 = ws0 + b[1] * c0 * c0; p01 = b[1] * c0 * c1; p11 = ws1 + b[1] * c1 * c1;
        ps0 = ws0 * sn[0] + b[0] * c0; ps1 = ws1 * sn[1] + b[0] * c1;
    }
    for (k = n - 1; k >= 0; k--) {
        const real_t (*bv)[2] = ws->bv[k], *vk = ws->v[k], *vp = k == 0 ? v_prev : ws->v[k - 1];
        real_t pb00, pb01, pb10, pb11, t00, t01, t10, t11, u00, u01, u10, u11;
        real_t quu00, quu01, quu11, qu0, qu1, gd0, gd1;
        real_t il00, l10, l11, il11, y00, y01, y10, y11, yw00, yw10, yw11, yq0, yq1, x1;
        /* pb = Pss B; t = B^T Pss + Psw^T (input x state); Quz_s = t A */
        pb00 = p00 * b00 + p01 * b10; pb01 = p00 * b01 + p01 * b11;
        pb10 = p01 * b00 + p11 * b10; pb11 = p01 * b01 + p11 * b11;
        gd0 = wd0 * (vk[0] - vp[0]);
        gd1 = wd1 * (vk[1] - vp[1]);
        qu0 = bv[0][0] + gd0 + b00 * ps0 + b10 * ps1 + pw0;
        qu1 = bv[1][0] + gd1 + b01 * ps0 + b11 * ps1 + pw1;
        t00 = pb00 + w00; t01 = pb10 + w10;
        t10 = pb01 + w01; t11 = pb11 + w11;
        u00 = t00 * a00 + t01 * a10; u01 = t00 * a01 + t01 * a11;
        u10 = t10 * a00 + t11 * a10; u11 = t10 * a01 + t11 * a11;
        /* Quu = input curvature + B^T Pss B + B^T Psw + Psw^T B + Pww */
        quu00 = bv[0][1] + wd0 + lambda + b00 * pb00 + b10 * pb10
              + BC_R(2.0) * (b00 * w00 + b10 * w10) + q00;
        quu11 = bv[1][1] + wd1 + lambda + b01 * pb01 + b11 * pb11
              + BC_R(2.0) * (b01 * w01 + b11 * w11) + q11;
        quu01 = b00 * pb01 + b10 * pb11 + b00 * w01 + b10 * w11 + w00 * b01 + w10 * b11 + q01;
        /* L = [[l00, 0], [l10, l11]]; only 1/l00 and 1/l11 are needed (two divisions a
         * stage, not nineteen). */
        if (!(quu00 > BC_R(0.0)) || !bc_isfinite(quu00)) return BC_ERR_NOT_PD;
        il00 = BC_R(1.0) / bc_sqrt(quu00);
        l10 = quu01 * il00;
        l11 = quu11 - l10 * l10;
        if (!(l11 > BC_R(64.0) * BC_EPS * quu11) || !bc_isfinite(l11)) return BC_ERR_NOT_PD;
        il11 = BC_R(1.0) / bc_sqrt(l11);
        y00 = u00 * il00; y01 = u01 * il00;
        y10 = (u10 - l10 * y00) * il11; y11 = (u11 - l10 * y01) * il11;
        yw00 = wd0 * il00;
        yw10 = -l10 * yw00 * il11;
        yw11 = wd1 * il11;
        yq0 = qu0 * il00;
        yq1 = (qu1 - l10 * yq0) * il11;
        /* K = -L^-T [Y | -Yw], kff = -L^-T yq */
        x1 = y10 * il11;
        ws->kfb[k][1][0] = -x1; ws->kfb[k][0][0] = -(y00 - l10 * x1) * il00;
        x1 = y11 * il11;
        ws->kfb[k][1][1] = -x1; ws->kfb[k][0][1] = -(y01 - l10 * x1) * il00;
        x1 = -yw10 * il11;
        ws->kfb[k][1][2] = -x1; ws->kfb[k][0][2] = (yw00 + l10 * x1) * il00;
        x1 = -yw11 * il11;
        ws->kfb[k][1][3] = -x1; ws->kfb[k][0][3] = (l10 * x1) * il00;
        x1 = yq1 * il11;
        ws->kff[k][1] = -x1; ws->kff[k][0] = -(yq0 - l10 * x1) * il00;
        if (k == 0) break;
        {
            const real_t *b = ws->bs[k], *sk = ws->s[k];
            const real_t h = b[1], qs0 = ws0 * sk[0] + b[0] * c0, qs1 = ws1 * sk[1] + b[0] * c1;
            /* pa = Pss A; Qzz_ss = Q_k + A^T Pss A, minus Y^T Y */
            const real_t pa00 = p00 * a00 + p01 * a10, pa01 = p00 * a01 + p01 * a11;
            const real_t pa10 = p01 * a00 + p11 * a10, pa11 = p01 * a01 + p11 * a11;
            const real_t n00 = ws0 + h * c0 * c0 + a00 * pa00 + a10 * pa10 - (y00 * y00 + y10 * y10);
            const real_t n01 = h * c0 * c1 + a00 * pa01 + a10 * pa11 - (y00 * y01 + y10 * y11);
            const real_t n11 = ws1 + h * c1 * c1 + a01 * pa01 + a11 * pa11 - (y01 * y01 + y11 * y11);
            const real_t nps0 = qs0 + a00 * ps0 + a10 * ps1 - (y00 * yq0 + y10 * yq1);
            const real_t nps1 = qs1 + a01 * ps0 + a11 * ps1 - (y01 * yq0 + y11 * yq1);
            /* Psw = Y^T Yw (Yw lower triangular: [[yw00, 0], [yw10, yw11]]) */
            w00 = y00 * yw00 + y10 * yw10; w01 = y10 * yw11;
            w10 = y01 * yw00 + y11 * yw10; w11 = y11 * yw11;
            q00 = wd0 - (yw00 * yw00 + yw10 * yw10);
            q01 = -(yw10 * yw11);
            q11 = wd1 - yw11 * yw11;
            pw0 = -gd0 + yw00 * yq0 + yw10 * yq1;
            pw1 = -gd1 + yw11 * yq1;
            p00 = n00; p01 = n01; p11 = n11;
            ps0 = nps0; ps1 = nps1;
        }
    }
    {   /* forward pass: z_0 = 0, dv_k = kff_k + K_k z_k, ds_{k+1} = A ds_k + B dv_k */
        real_t z0 = BC_R(0.0), z1 = BC_R(0.0), z2 = BC_R(0.0), z3 = BC_R(0.0);
        ws->ds[0][0] = ws->ds[0][1] = BC_R(0.0);
        for (k = 0; k < n; k++) {
            const real_t (*K)[4] = ws->kfb[k];
            const real_t d0 = ws->kff[k][0] + K[0][0] * z0 + K[0][1] * z1 + K[0][2] * z2 + K[0][3] * z3;
            const real_t d1 = ws->kff[k][1] + K[1][0] * z0 + K[1][1] * z1 + K[1][2] * z2 + K[1][3] * z3;
            const real_t s0 = a00 * z0 + a01 * z1 + b00 * d0 + b01 * d1;
            const real_t s1 = a10 * z0 + a11 * z1 + b10 * d0 + b11 * d1;
            ws->dv[k][0] = d0; ws->dv[k][1] = d1;
            ws->ds[k + 1][0] = s0; ws->ds[k + 1][1] = s1;
            z0 = s0; z1 = s1; z2 = d0; z3 = d1;
        }
    }
    return BC_OK;
}

void bc_mpc_guess(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                  const real_t s0[BC_NS]) {
    /* Capture-point feedback, ankle first, then L_c for what the ankle cannot give:
     * y_dot = w y - w L_c + u_a, and u = -k_cp y makes y_dot = -w y. */
    real_t s[BC_NS];
    int k;
    s[0] = s0[0]; s[1] = s0[1];
    for (k = 0; k < p->horizon; k++) {
        real_t w = p->alip.omega;
        real_t y = p->alip.m * p->alip.z * w * s[0] + s[1];
        real_t u = -p->k_cp * y;
        real_t lim_a = cfg->guess_clip * p->vmax[1], lim_l = cfg->guess_clip * p->vmax[0];
        real_t ua = bc_clamp(u, -lim_a, lim_a);
        real_t lc = bc_clamp(-(u - ua) / w, -lim_l, lim_l);
        ws->v[k][0] = lc;
        ws->v[k][1] = ua;
        bc_alip_predict(&p->alip, s, ws->v[k], s);
    }
}

void bc_mpc_shift(const bc_mpc_prob_t *p, bc_mpc_ws_t *ws, real_t frac) {
    int k, i, n = p->horizon;
    for (k = 0; k + 1 < n; k++)
        for (i = 0; i < BC_NV; i++)
            ws->v[k][i] += frac * (ws->v[k + 1][i] - ws->v[k][i]);
}

/* Largest step along (dv, ds) keeping every barrier argument strictly inside: the least
 * ratio (bound - x) / |d| over the terms moving toward a bound. The ratios are compared
 * cross-multiplied (num * best_den < best_num * den, both denominators > 0), so a single
 * division gives the result. */
static real_t max_step(const bc_mpc_prob_t *p, const bc_mpc_ws_t *ws) {
    real_t bn = BC_REAL_MAX, bd = BC_R(1.0);
    int k, i, n = p->horizon;
    for (k = 0; k < n; k++) {
        for (i = 0; i < BC_NV; i++) {
            real_t d = ws->dv[k][i], x = ws->v[k][i], b = p->vmax[i];
            real_t num = d > BC_R(0.0) ? b - x : b + x, den = bc_fabs(d);
            if (num * bd < bn * den) { bn = num; bd = den; }
        }
    }
    for (k = 1; k <= n; k++) {
        real_t y = p->c[0] * ws->s[k][0] + p->c[1] * ws->s[k][1];
        real_t d = p->c[0] * ws->ds[k][0] + p->c[1] * ws->ds[k][1], b = ws->zeta_eff;
        real_t num = d > BC_R(0.0) ? b - y : b + y, den = bc_fabs(d);
        if (num * bd < bn * den) { bn = num; bd = den; }
    }
    return bn < BC_REAL_MAX ? bn / bd : BC_REAL_MAX;
}

static real_t norm2(const real_t *x, int n) { return bc_sqrt(bc_la_dot(x, x, n)); }

#define BC_MPC_ITER_HARD_MAX 200  /* compile-time bound on any cap */

void bc_mpc_solve(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                  const real_t s0[BC_NS], const real_t v_prev[BC_NV], int warm,
                  int max_iter, bc_mpc_result_t *res) {
    int n = p->horizon, nv = 2 * n, it = 0, k, code = BC_MPC_MAXITER, pass, ls_max;
    real_t f, gn = BC_R(0.0);
    real_t *v = &ws->v[0][0], *g = &ws->g[0][0], *dv = &ws->dv[0][0];
    res->flags = 0u;
    ws->zeta_eff = p->zeta;
    if (max_iter > BC_MPC_ITER_HARD_MAX) max_iter = BC_MPC_ITER_HARD_MAX;
    if (!bc_isfinite(s0[0]) || !bc_isfinite(s0[1]) || !bc_isfinite(v_prev[0])
        || !bc_isfinite(v_prev[1])) {
        ws->valid = 0;
        res->code = BC_MPC_DIVERGED; res->iters = 0; res->cost = BC_REAL_MAX;
        res->grad_norm = BC_REAL_MAX;
        res->v0[0] = res->v0[1] = res->v1[0] = res->v1[1] = BC_R(0.0);
        return;
    }
    f = (warm && ws->valid) ? bc_mpc_cost(cfg, p, ws, s0, v_prev, v) : BC_REAL_MAX;
    ls_max = f < BC_REAL_MAX ? cfg->ls_max_warm : cfg->ls_max;
    if (f >= BC_REAL_MAX) {
        bc_mpc_guess(cfg, p, ws, s0);
        res->flags |= BC_MPC_F_COLD;
        f = bc_mpc_cost(cfg, p, ws, s0, v_prev, v);
        if (f >= BC_REAL_MAX) {
            /* Start beyond the capture barrier: shift the barrier out so the rollout is
             * strictly inside it, and report it. */
            real_t ymax = BC_R(0.0);
            for (k = 1; k <= n; k++)
                ymax = bc_max(ymax, bc_fabs(p->c[0] * ws->s[k][0] + p->c[1] * ws->s[k][1]));
            ws->zeta_eff = bc_max(p->zeta, ymax / cfg->relax_margin);
            res->flags |= BC_MPC_F_RELAXED;
            f = bc_mpc_cost(cfg, p, ws, s0, v_prev, v);
        }
    }
    /* Invariant at the top of each pass: f = f(V); the gradient then leaves ws->s the
     * states of V, which the line search moves along ds. */
    for (pass = 0; pass <= BC_MPC_ITER_HARD_MAX; pass++) {
        real_t gd, alpha, amax, ft = BC_REAL_MAX, step;
        int ls, accepted = 0, newton_ok = 0;
        if (!bc_isfinite(f) || f >= BC_REAL_MAX) { code = BC_MPC_DIVERGED; break; }
        if (f < cfg->eps_cost) { code = BC_MPC_ZERO_COST; gn = BC_R(0.0); break; }
        bc_mpc_grad(cfg, p, ws, s0, v_prev, v, g);
        gn = norm2(g, nv);
        if (!bc_isfinite(gn)) { code = BC_MPC_DIVERGED; break; }
        if (gn < cfg->eps_grad) { code = BC_MPC_FOOC; break; }
        if (it >= max_iter) { code = BC_MPC_MAXITER; break; }
        if (cfg->solver == BC_SOLVER_NEWTON) {
            if (bc_mpc_newton_dir(cfg, p, ws, v_prev, BC_R(0.0)) == BC_OK) newton_ok = 1;
            else {
                res->flags |= BC_MPC_F_LEVENBERG;
                newton_ok = bc_mpc_newton_dir(cfg, p, ws, v_prev,
                                              cfg->lm_lambda * (BC_R(1.0) + gn)) == BC_OK;
            }
        }
        gd = newton_ok ? bc_la_dot(g, dv, nv) : BC_R(0.0);
        if (!(gd < BC_R(0.0))) {
            /* Gradient step (NGD, or a failed Newton direction): its state change. */
            real_t zero[BC_NS] = { BC_R(0.0), BC_R(0.0) };
            for (k = 0; k < nv; k++) dv[k] = -g[k];
            gd = -gn * gn;
            rollout(p, zero, dv, ws->ds);
            newton_ok = 0;
        }
        amax = max_step(p, ws);
        alpha = newton_ok ? BC_R(1.0) : (cfg->solver == BC_SOLVER_NEWTON ? BC_R(1.0) / gn
                                                                        : cfg->ngd_alpha0);
        alpha = bc_min(alpha, cfg->ftb_tau * amax);
        for (ls = 0; ls < ls_max; ls++) {
            ft = cost_at(cfg, p, ws, v_prev, v, dv, alpha);
            /* Armijo, with the cost's round-off allowed for: in float32 near the optimum
             * the predicted decrease is below the noise of f, and backtracking on noise
             * only burns the tick. */
            if (ft < BC_REAL_MAX && ft <= f + cfg->ls_c1 * alpha * gd + BC_R(8.0) * BC_EPS * f) {
                accepted = 1;
                break;
            }
            alpha *= cfg->ls_beta;
        }
        if (!accepted) { code = BC_MPC_ZERO_CHANGE; break; }
        /* ws->s is not moved along: the gradient that follows rolls V out again. */
        for (k = 0; k < nv; k++) v[k] += alpha * dv[k];
        it++;
        step = alpha * norm2(dv, nv);
        /* No change: a step below the threshold, or a decrease lost in round-off. */
        if (step < cfg->eps_step || f - ft <= BC_R(8.0) * BC_EPS * f) {
            f = ft;
            code = BC_MPC_ZERO_CHANGE;
            bc_mpc_grad(cfg, p, ws, s0, v_prev, v, g);
            gn = norm2(g, nv);
            break;
        }
        f = ft;
    }
    res->code = code;
    res->iters = it;
    res->cost = f;
    res->grad_norm = gn;
    res->v0[0] = ws->v[0][0]; res->v0[1] = ws->v[0][1];
    res->v1[0] = ws->v[n > 1 ? 1 : 0][0]; res->v1[1] = ws->v[n > 1 ? 1 : 0][1];
    if (code == BC_MPC_DIVERGED || !bc_isfinite(res->v0[0]) || !bc_isfinite(res->v0[1])
        || !bc_isfinite(res->v1[0]) || !bc_isfinite(res->v1[1])) {
        res->code = BC_MPC_DIVERGED;
        res->v0[0] = res->v0[1] = res->v1[0] = res->v1[1] = BC_R(0.0);
        ws->valid = 0;
    } else {
        ws->valid = 1;
    }
}
