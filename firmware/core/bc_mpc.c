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

/* -log(1 - (y/b)^2) and its first two derivatives in y; returns 0 outside |y| < b. */
static inline int bar(real_t y, real_t b, real_t *f, real_t *d1, real_t *d2) {
    real_t r = y / b, den = BC_R(1.0) - r * r;
    if (!(den > BC_R(0.0))) return 0;
    if (f) *f = -bc_log_fast(den);
    if (d1) *d1 = BC_R(2.0) * r / (b * den);
    if (d2) *d2 = BC_R(2.0) * (BC_R(1.0) + r * r) / (b * b * den * den);
    return 1;
}

static void rollout(const bc_mpc_prob_t *p, const real_t s0[BC_NS], const real_t *v,
                    real_t (*s)[BC_NS]) {
    int k;
    s[0][0] = s0[0]; s[0][1] = s0[1];
    for (k = 0; k < p->horizon; k++) bc_alip_predict(&p->alip, s[k], &v[2 * k], s[k + 1]);
}

real_t bc_mpc_cost(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                   const real_t s0[BC_NS], const real_t v_prev[BC_NV], const real_t *v) {
    real_t f = BC_R(0.0), b;
    int k, i, n = p->horizon;
    rollout(p, s0, v, ws->s);
    for (k = 0; k < n; k++) {
        const real_t *vp = k == 0 ? v_prev : &v[2 * (k - 1)];
        for (i = 0; i < BC_NV; i++) {
            real_t dv = v[2 * k + i] - vp[i];
            f += cfg->w_d[i] * dv * dv;
            if (!bar(v[2 * k + i], p->vmax[i], &b, 0, 0)) return BC_REAL_MAX;
            f += cfg->w_v2 * b;
        }
    }
    for (k = 1; k <= n; k++) {
        real_t y = p->c[0] * ws->s[k][0] + p->c[1] * ws->s[k][1];
        f += cfg->w_s[0] * ws->s[k][0] * ws->s[k][0] + cfg->w_s[1] * ws->s[k][1] * ws->s[k][1];
        if (!bar(y, ws->zeta_eff, &b, 0, 0)) return BC_REAL_MAX;
        f += cfg->w_cp * b;
    }
    return bc_isfinite(f) ? f : BC_REAL_MAX;
}

/* Stage derivatives of the state cost at s_k: gradient qs (2) and the barrier curvature
 * h (scalar, times c c^T). */
static inline void state_derivs(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, real_t zeta,
                         const real_t s[BC_NS], real_t qs[BC_NS], real_t *h) {
    real_t y = p->c[0] * s[0] + p->c[1] * s[1], d1 = BC_R(0.0), d2 = BC_R(0.0);
    (void)bar(y, zeta, 0, &d1, &d2);
    qs[0] = BC_R(2.0) * cfg->w_s[0] * s[0] + cfg->w_cp * d1 * p->c[0];
    qs[1] = BC_R(2.0) * cfg->w_s[1] * s[1] + cfg->w_cp * d1 * p->c[1];
    *h = cfg->w_cp * d2;
}

void bc_mpc_grad(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                 const real_t s0[BC_NS], const real_t v_prev[BC_NV], const real_t *v,
                 real_t *grad) {
    const bc_alip_t *a = &p->alip;
    real_t lam[BC_NS] = { BC_R(0.0), BC_R(0.0) };  /* adjoint d f / d s_{k+1} */
    int k, i, n = p->horizon;
    rollout(p, s0, v, ws->s);
    for (k = n - 1; k >= 0; k--) {
        real_t qs[BC_NS], h, l0, l1;
        state_derivs(cfg, p, ws->zeta_eff, ws->s[k + 1], qs, &h);
        lam[0] += qs[0];
        lam[1] += qs[1];
        for (i = 0; i < BC_NV; i++) {
            real_t d1 = BC_R(0.0);
            const real_t *vp = k == 0 ? v_prev : &v[2 * (k - 1)];
            real_t gv = a->bd[0][i] * lam[0] + a->bd[1][i] * lam[1];
            (void)bar(v[2 * k + i], p->vmax[i], 0, &d1, 0);
            gv += cfg->w_v2 * d1 + BC_R(2.0) * cfg->w_d[i] * (v[2 * k + i] - vp[i]);
            if (k + 1 < n) gv -= BC_R(2.0) * cfg->w_d[i] * (v[2 * (k + 1) + i] - v[2 * k + i]);
            grad[2 * k + i] = gv;
        }
        /* lam_k = q_k + A^T lam_{k+1}, ready for the next (earlier) stage. */
        l0 = a->ad[0][0] * lam[0] + a->ad[1][0] * lam[1];
        l1 = a->ad[0][1] * lam[0] + a->ad[1][1] * lam[1];
        lam[0] = l0; lam[1] = l1;
    }
}

void bc_mpc_hessian(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                    const real_t s0[BC_NS], const real_t *v, real_t *hess) {
    const bc_alip_t *a = &p->alip;
    int n = p->horizon, nv = 2 * n, j, l, k, i, r, c;
    rollout(p, s0, v, ws->s);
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
                state_derivs(cfg, p, ws->zeta_eff, ws->s[k], qs, &h);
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
            real_t d2 = BC_R(0.0);
            int d = 2 * k + i;
            (void)bar(v[d], p->vmax[i], 0, 0, &d2);
            hess[d * nv + d] += cfg->w_v2 * d2 + BC_R(2.0) * cfg->w_d[i];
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
     *   K = -L^-T [Y | -Yw],    kff = -L^-T yq. */
    const real_t (*A)[2] = p->alip.ad, (*B)[2] = p->alip.bd;
    const real_t c0 = p->c[0], c1 = p->c[1];
    const real_t wd0 = BC_R(2.0) * cfg->w_d[0], wd1 = BC_R(2.0) * cfg->w_d[1];
    const real_t ws0 = BC_R(2.0) * cfg->w_s[0], ws1 = BC_R(2.0) * cfg->w_s[1];
    real_t pss[2][2], psw[2][2], pww[2][2], ps[2], pw[2];
    int n = p->horizon, k, i, r;
    {
        real_t qs[BC_NS], h;
        state_derivs(cfg, p, ws->zeta_eff, ws->s[n], qs, &h);
        pss[0][0] = ws0 + h * c0 * c0; pss[0][1] = h * c0 * c1; pss[1][0] = pss[0][1];
        pss[1][1] = ws1 + h * c1 * c1;
        psw[0][0] = psw[0][1] = psw[1][0] = psw[1][1] = BC_R(0.0);
        pww[0][0] = pww[0][1] = pww[1][0] = pww[1][1] = BC_R(0.0);
        ps[0] = qs[0]; ps[1] = qs[1]; pw[0] = pw[1] = BC_R(0.0);
    }
    for (k = n - 1; k >= 0; k--) {
        real_t pb[2][2], t[2][2], qus[2][2], quu00, quu01, quu11, qu[2], gd[2];
        real_t l00, l10, l11, y[2][2], yw00, yw10, yw11, yq0, yq1;
        for (r = 0; r < 2; r++) {  /* pb = Pss B */
            pb[r][0] = pss[r][0] * B[0][0] + pss[r][1] * B[1][0];
            pb[r][1] = pss[r][0] * B[0][1] + pss[r][1] * B[1][1];
        }
        for (i = 0; i < 2; i++) {
            real_t d1 = BC_R(0.0), d2 = BC_R(0.0);
            const real_t vp = k == 0 ? v_prev[i] : ws->v[k - 1][i];
            (void)bar(ws->v[k][i], p->vmax[i], 0, &d1, &d2);
            gd[i] = BC_R(2.0) * cfg->w_d[i] * (ws->v[k][i] - vp);
            qu[i] = cfg->w_v2 * d1 + gd[i] + B[0][i] * ps[0] + B[1][i] * ps[1] + pw[i];
            /* t = B^T Pss + Psw^T (input x state) */
            t[i][0] = pb[0][i] + psw[0][i];
            t[i][1] = pb[1][i] + psw[1][i];
            if (i == 0) quu00 = cfg->w_v2 * d2 + wd0 + lambda;
            else quu11 = cfg->w_v2 * d2 + wd1 + lambda;
        }
        /* Quu += B^T Pss B + B^T Psw + Psw^T B + Pww */
        quu00 += B[0][0] * pb[0][0] + B[1][0] * pb[1][0]
               + BC_R(2.0) * (B[0][0] * psw[0][0] + B[1][0] * psw[1][0]) + pww[0][0];
        quu11 += B[0][1] * pb[0][1] + B[1][1] * pb[1][1]
               + BC_R(2.0) * (B[0][1] * psw[0][1] + B[1][1] * psw[1][1]) + pww[1][1];
        quu01 = B[0][0] * pb[0][1] + B[1][0] * pb[1][1]
              + B[0][0] * psw[0][1] + B[1][0] * psw[1][1]
              + psw[0][0] * B[0][1] + psw[1][0] * B[1][1] + pww[0][1];
        for (i = 0; i < 2; i++) {  /* Quz_s = t A */
            qus[i][0] = t[i][0] * A[0][0] + t[i][1] * A[1][0];
            qus[i][1] = t[i][0] * A[0][1] + t[i][1] * A[1][1];
        }
        if (!(quu00 > BC_R(0.0)) || !bc_isfinite(quu00)) return BC_ERR_NOT_PD;
        l00 = bc_sqrt(quu00);
        l10 = quu01 / l00;
        l11 = quu11 - l10 * l10;
        if (!(l11 > BC_R(64.0) * BC_EPS * quu11) || !bc_isfinite(l11)) return BC_ERR_NOT_PD;
        l11 = bc_sqrt(l11);
        for (i = 0; i < 2; i++) {
            y[0][i] = qus[0][i] / l00;
            y[1][i] = (qus[1][i] - l10 * y[0][i]) / l11;
        }
        yw00 = wd0 / l00;
        yw10 = -l10 * yw00 / l11;
        yw11 = wd1 / l11;
        yq0 = qu[0] / l00;
        yq1 = (qu[1] - l10 * yq0) / l11;
        {   /* K = -L^-T [Y | -Yw], kff = -L^-T yq */
            real_t x1;
            for (i = 0; i < 2; i++) {
                x1 = y[1][i] / l11;
                ws->kfb[k][1][i] = -x1;
                ws->kfb[k][0][i] = -(y[0][i] - l10 * x1) / l00;
            }
            x1 = -yw10 / l11;
            ws->kfb[k][1][2] = -x1;
            ws->kfb[k][0][2] = -(-yw00 - l10 * x1) / l00;
            x1 = -yw11 / l11;
            ws->kfb[k][1][3] = -x1;
            ws->kfb[k][0][3] = -(BC_R(0.0) - l10 * x1) / l00;
            x1 = yq1 / l11;
            ws->kff[k][1] = -x1;
            ws->kff[k][0] = -(yq0 - l10 * x1) / l00;
        }
        if (k == 0) break;
        {
            real_t qs[BC_NS], h, pa[2][2], n00, n01, n11, nps0, nps1;
            state_derivs(cfg, p, ws->zeta_eff, ws->s[k], qs, &h);
            for (r = 0; r < 2; r++) {  /* pa = Pss A */
                pa[r][0] = pss[r][0] * A[0][0] + pss[r][1] * A[1][0];
                pa[r][1] = pss[r][0] * A[0][1] + pss[r][1] * A[1][1];
            }
            /* Qzz_ss = Q_k + A^T Pss A, minus Y^T Y */
            n00 = ws0 + h * c0 * c0 + A[0][0] * pa[0][0] + A[1][0] * pa[1][0]
                - (y[0][0] * y[0][0] + y[1][0] * y[1][0]);
            n01 = h * c0 * c1 + A[0][0] * pa[0][1] + A[1][0] * pa[1][1]
                - (y[0][0] * y[0][1] + y[1][0] * y[1][1]);
            n11 = ws1 + h * c1 * c1 + A[0][1] * pa[0][1] + A[1][1] * pa[1][1]
                - (y[0][1] * y[0][1] + y[1][1] * y[1][1]);
            nps0 = qs[0] + A[0][0] * ps[0] + A[1][0] * ps[1] - (y[0][0] * yq0 + y[1][0] * yq1);
            nps1 = qs[1] + A[0][1] * ps[0] + A[1][1] * ps[1] - (y[0][1] * yq0 + y[1][1] * yq1);
            /* Psw = Y^T Yw (Yw lower triangular: [[yw00, 0], [yw10, yw11]]) */
            psw[0][0] = y[0][0] * yw00 + y[1][0] * yw10;
            psw[0][1] = y[1][0] * yw11;
            psw[1][0] = y[0][1] * yw00 + y[1][1] * yw10;
            psw[1][1] = y[1][1] * yw11;
            pww[0][0] = wd0 - (yw00 * yw00 + yw10 * yw10);
            pww[0][1] = -(yw10 * yw11);
            pww[1][0] = pww[0][1];
            pww[1][1] = wd1 - yw11 * yw11;
            pw[0] = -gd[0] + yw00 * yq0 + yw10 * yq1;
            pw[1] = -gd[1] + yw11 * yq1;
            pss[0][0] = n00; pss[0][1] = n01; pss[1][0] = n01; pss[1][1] = n11;
            ps[0] = nps0; ps[1] = nps1;
        }
    }
    {   /* forward pass: z_0 = 0 */
        real_t z0 = BC_R(0.0), z1 = BC_R(0.0), z2 = BC_R(0.0), z3 = BC_R(0.0);
        ws->ds[0][0] = ws->ds[0][1] = BC_R(0.0);
        for (k = 0; k < n; k++) {
            for (i = 0; i < 2; i++)
                ws->dv[k][i] = ws->kff[k][i] + ws->kfb[k][i][0] * z0 + ws->kfb[k][i][1] * z1
                             + ws->kfb[k][i][2] * z2 + ws->kfb[k][i][3] * z3;
            bc_alip_predict(&p->alip, ws->ds[k], ws->dv[k], ws->ds[k + 1]);
            z0 = ws->ds[k + 1][0]; z1 = ws->ds[k + 1][1];
            z2 = ws->dv[k][0]; z3 = ws->dv[k][1];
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

/* Largest step along (dv, ds) keeping every barrier argument strictly inside. */
static real_t max_step(const bc_mpc_prob_t *p, const bc_mpc_ws_t *ws) {
    real_t amax = BC_REAL_MAX;
    int k, i, n = p->horizon;
    for (k = 0; k < n; k++) {
        for (i = 0; i < BC_NV; i++) {
            real_t d = ws->dv[k][i], x = ws->v[k][i], b = p->vmax[i];
            if (d > BC_R(0.0)) amax = bc_min(amax, (b - x) / d);
            else if (d < BC_R(0.0)) amax = bc_min(amax, (-b - x) / d);
        }
    }
    for (k = 1; k <= n; k++) {
        real_t y = p->c[0] * ws->s[k][0] + p->c[1] * ws->s[k][1];
        real_t d = p->c[0] * ws->ds[k][0] + p->c[1] * ws->ds[k][1], b = ws->zeta_eff;
        if (d > BC_R(0.0)) amax = bc_min(amax, (b - y) / d);
        else if (d < BC_R(0.0)) amax = bc_min(amax, (-b - y) / d);
    }
    return amax;
}

static real_t norm2(const real_t *x, int n) { return bc_sqrt(bc_la_dot(x, x, n)); }

/* f(V + alpha dV) from the states s + alpha ds (linear dynamics: no rollout). */
static real_t cost_along(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, const bc_mpc_ws_t *ws,
                         const real_t v_prev[BC_NV], real_t alpha) {
    real_t f = BC_R(0.0), b;
    int k, i, n = p->horizon;
    for (k = 0; k < n; k++) {
        for (i = 0; i < BC_NV; i++) {
            real_t v = ws->v[k][i] + alpha * ws->dv[k][i];
            real_t vp = k == 0 ? v_prev[i] : ws->v[k - 1][i] + alpha * ws->dv[k - 1][i];
            f += cfg->w_d[i] * (v - vp) * (v - vp);
            if (!bar(v, p->vmax[i], &b, 0, 0)) return BC_REAL_MAX;
            f += cfg->w_v2 * b;
        }
        {
            real_t x = ws->s[k + 1][0] + alpha * ws->ds[k + 1][0];
            real_t l = ws->s[k + 1][1] + alpha * ws->ds[k + 1][1];
            f += cfg->w_s[0] * x * x + cfg->w_s[1] * l * l;
            if (!bar(p->c[0] * x + p->c[1] * l, ws->zeta_eff, &b, 0, 0)) return BC_REAL_MAX;
            f += cfg->w_cp * b;
        }
    }
    return bc_isfinite(f) ? f : BC_REAL_MAX;
}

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
    /* Invariant at the top of each pass: ws->s holds the states of V, f = f(V). */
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
            ft = cost_along(cfg, p, ws, v_prev, alpha);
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
        for (k = 0; k < nv; k++) v[k] += alpha * dv[k];
        for (k = 1; k <= n; k++) {
            ws->s[k][0] += alpha * ws->ds[k][0];
            ws->s[k][1] += alpha * ws->ds[k][1];
        }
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
