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
    c->ls_max = 30;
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
static int bar(real_t y, real_t b, real_t *f, real_t *d1, real_t *d2) {
    real_t r = y / b, den = BC_R(1.0) - r * r;
    if (!(den > BC_R(0.0))) return 0;
    if (f) *f = -bc_log(den);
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
static void state_derivs(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, real_t zeta,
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
                      const real_t s0[BC_NS], const real_t v_prev[BC_NV], real_t lambda) {
    const bc_alip_t *a = &p->alip;
    /* Value function of z = [ds_k, dv_{k-1}]: 1/2 z^T P z + pv^T z. */
    real_t P[4][4], pv[4];
    int n = p->horizon, k, i, j, r, c;
    rollout(p, s0, &ws->v[0][0], ws->s);
    {   /* terminal: P = blkdiag(Q_P, 0) */
        real_t qs[BC_NS], h;
        state_derivs(cfg, p, ws->zeta_eff, ws->s[n], qs, &h);
        for (r = 0; r < 4; r++) { pv[r] = BC_R(0.0); for (c = 0; c < 4; c++) P[r][c] = BC_R(0.0); }
        for (r = 0; r < 2; r++) {
            pv[r] = qs[r];
            for (c = 0; c < 2; c++)
                P[r][c] = (r == c ? BC_R(2.0) * cfg->w_s[r] : BC_R(0.0)) + h * p->c[r] * p->c[c];
        }
    }
    for (k = n - 1; k >= 0; k--) {
        real_t pb[2][2], quu[2][2], qus[2][2], qu[2], qzz[2][2], qz[2], gd[2], l[4];
        real_t qs[BC_NS] = { BC_R(0.0), BC_R(0.0) }, h = BC_R(0.0);
        if (k >= 1) state_derivs(cfg, p, ws->zeta_eff, ws->s[k], qs, &h);
        /* pb = Pss B */
        for (r = 0; r < 2; r++)
            for (c = 0; c < 2; c++) pb[r][c] = P[r][0] * a->bd[0][c] + P[r][1] * a->bd[1][c];
        for (i = 0; i < 2; i++) {
            real_t d2 = BC_R(0.0), d1 = BC_R(0.0);
            const real_t vp = k == 0 ? v_prev[i] : ws->v[k - 1][i];
            (void)bar(ws->v[k][i], p->vmax[i], 0, &d1, &d2);
            gd[i] = BC_R(2.0) * cfg->w_d[i] * (ws->v[k][i] - vp);
            qu[i] = cfg->w_v2 * d1 + gd[i] + a->bd[0][i] * pv[0] + a->bd[1][i] * pv[1] + pv[2 + i];
            for (j = 0; j < 2; j++) {
                /* B^T Pss B + B^T Psw + Pws B + Pww */
                quu[i][j] = a->bd[0][i] * pb[0][j] + a->bd[1][i] * pb[1][j]
                          + a->bd[0][i] * P[0][2 + j] + a->bd[1][i] * P[1][2 + j]
                          + P[2 + i][0] * a->bd[0][j] + P[2 + i][1] * a->bd[1][j]
                          + P[2 + i][2 + j];
            }
            quu[i][i] += cfg->w_v2 * d2 + BC_R(2.0) * cfg->w_d[i] + lambda;
        }
        /* Quz_s = (B^T Pss + Pws) A */
        for (i = 0; i < 2; i++) {
            real_t t0 = pb[0][i] + P[2 + i][0], t1 = pb[1][i] + P[2 + i][1];
            qus[i][0] = t0 * a->ad[0][0] + t1 * a->ad[1][0];
            qus[i][1] = t0 * a->ad[0][1] + t1 * a->ad[1][1];
        }
        /* Qzz_ss = Q_k + A^T Pss A, qz_s = q_k + A^T ps */
        for (r = 0; r < 2; r++) {
            for (c = 0; c < 2; c++) {
                real_t sum = (k >= 1 ? ((r == c ? BC_R(2.0) * cfg->w_s[r] : BC_R(0.0))
                                        + h * p->c[r] * p->c[c]) : BC_R(0.0));
                int x, y;
                for (x = 0; x < 2; x++) for (y = 0; y < 2; y++) sum += a->ad[x][r] * P[x][y] * a->ad[y][c];
                qzz[r][c] = sum;
            }
            qz[r] = qs[r] + a->ad[0][r] * pv[0] + a->ad[1][r] * pv[1];
        }
        /* 2x2 Cholesky of Quu. */
        l[0] = quu[0][0];
        if (!(l[0] > BC_R(0.0)) || !bc_isfinite(l[0])) return BC_ERR_NOT_PD;
        l[0] = bc_sqrt(l[0]);
        l[1] = quu[1][0] / l[0];
        l[2] = quu[1][1] - l[1] * l[1];
        if (!(l[2] > BC_R(64.0) * BC_EPS * quu[1][1]) || !bc_isfinite(l[2])) return BC_ERR_NOT_PD;
        l[2] = bc_sqrt(l[2]);
        {
            /* K = -Quu^-1 [Quz_s | -2 Wd], kff = -Quu^-1 qu; columns solved one by one. */
            real_t rhs[5][2];
            int col;
            rhs[0][0] = qus[0][0]; rhs[0][1] = qus[1][0];
            rhs[1][0] = qus[0][1]; rhs[1][1] = qus[1][1];
            rhs[2][0] = -BC_R(2.0) * cfg->w_d[0]; rhs[2][1] = BC_R(0.0);
            rhs[3][0] = BC_R(0.0); rhs[3][1] = -BC_R(2.0) * cfg->w_d[1];
            rhs[4][0] = qu[0]; rhs[4][1] = qu[1];
            for (col = 0; col < 5; col++) {
                real_t y0 = rhs[col][0] / l[0];
                real_t y1 = (rhs[col][1] - l[1] * y0) / l[2];
                real_t x1 = y1 / l[2];
                real_t x0 = (y0 - l[1] * x1) / l[0];
                if (col < 4) { ws->kfb[k][0][col] = -x0; ws->kfb[k][1][col] = -x1; }
                else { ws->kff[k][0] = -x0; ws->kff[k][1] = -x1; }
            }
            if (k == 0) break;
            /* P_k = Qzz + Quz^T K, pv_k = qz + Quz^T kff, with Quz = [qus | -2 Wd]. */
            {
                real_t quz[2][4], np[4][4], npv[4];
                for (i = 0; i < 2; i++) {
                    quz[i][0] = qus[i][0]; quz[i][1] = qus[i][1];
                    quz[i][2] = i == 0 ? -BC_R(2.0) * cfg->w_d[0] : BC_R(0.0);
                    quz[i][3] = i == 1 ? -BC_R(2.0) * cfg->w_d[1] : BC_R(0.0);
                }
                for (r = 0; r < 4; r++) {
                    for (c = 0; c < 4; c++) {
                        real_t base = BC_R(0.0);
                        if (r < 2 && c < 2) base = qzz[r][c];
                        else if (r >= 2 && r == c) base = BC_R(2.0) * cfg->w_d[r - 2];
                        np[r][c] = base + quz[0][r] * ws->kfb[k][0][c] + quz[1][r] * ws->kfb[k][1][c];
                    }
                    npv[r] = (r < 2 ? qz[r] : -gd[r - 2])
                           + quz[0][r] * ws->kff[k][0] + quz[1][r] * ws->kff[k][1];
                }
                for (r = 0; r < 4; r++) {
                    pv[r] = npv[r];
                    for (c = 0; c < 4; c++) P[r][c] = BC_R(0.5) * (np[r][c] + np[c][r]);
                }
            }
        }
    }
    {   /* forward pass: z_0 = 0 */
        real_t z[4] = { BC_R(0.0), BC_R(0.0), BC_R(0.0), BC_R(0.0) };
        ws->ds[0][0] = ws->ds[0][1] = BC_R(0.0);
        for (k = 0; k < n; k++) {
            for (i = 0; i < 2; i++)
                ws->dv[k][i] = ws->kff[k][i] + ws->kfb[k][i][0] * z[0] + ws->kfb[k][i][1] * z[1]
                             + ws->kfb[k][i][2] * z[2] + ws->kfb[k][i][3] * z[3];
            bc_alip_predict(a, ws->ds[k], ws->dv[k], ws->ds[k + 1]);
            z[0] = ws->ds[k + 1][0]; z[1] = ws->ds[k + 1][1];
            z[2] = ws->dv[k][0]; z[3] = ws->dv[k][1];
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

void bc_mpc_solve(const bc_mpc_cfg_t *cfg, const bc_mpc_prob_t *p, bc_mpc_ws_t *ws,
                  const real_t s0[BC_NS], const real_t v_prev[BC_NV], int warm,
                  int max_iter, bc_mpc_result_t *res) {
    int n = p->horizon, nv = 2 * n, it = 0, k, code = BC_MPC_MAXITER;
    real_t f, gn = BC_R(0.0);
    real_t *v = &ws->v[0][0], *g = &ws->g[0][0], *dv = &ws->dv[0][0], *vt = &ws->vt[0][0];
    res->flags = 0u;
    ws->zeta_eff = p->zeta;
    if (!bc_isfinite(s0[0]) || !bc_isfinite(s0[1]) || !bc_isfinite(v_prev[0])
        || !bc_isfinite(v_prev[1])) {
        ws->valid = 0;
        res->code = BC_MPC_DIVERGED; res->iters = 0; res->cost = BC_REAL_MAX;
        res->grad_norm = BC_REAL_MAX;
        res->v0[0] = res->v0[1] = res->v1[0] = res->v1[1] = BC_R(0.0);
        return;
    }
    f = (warm && ws->valid) ? bc_mpc_cost(cfg, p, ws, s0, v_prev, v) : BC_REAL_MAX;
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
    for (;;) {
        real_t gd, alpha, amax, ft = BC_REAL_MAX, step;
        int ls, accepted = 0;
        if (!bc_isfinite(f) || f >= BC_REAL_MAX) { code = BC_MPC_DIVERGED; break; }
        if (f < cfg->eps_cost) { code = BC_MPC_ZERO_COST; gn = BC_R(0.0); break; }
        bc_mpc_grad(cfg, p, ws, s0, v_prev, v, g);
        gn = norm2(g, nv);
        if (!bc_isfinite(gn)) { code = BC_MPC_DIVERGED; break; }
        if (gn < cfg->eps_grad) { code = BC_MPC_FOOC; break; }
        if (it >= max_iter) { code = BC_MPC_MAXITER; break; }
        if (cfg->solver == BC_SOLVER_NEWTON) {
            if (bc_mpc_newton_dir(cfg, p, ws, s0, v_prev, BC_R(0.0)) != BC_OK) {
                res->flags |= BC_MPC_F_LEVENBERG;
                if (bc_mpc_newton_dir(cfg, p, ws, s0, v_prev, cfg->lm_lambda * (BC_R(1.0) + gn)) != BC_OK)
                    for (k = 0; k < nv; k++) dv[k] = -g[k];
            }
        } else {
            for (k = 0; k < nv; k++) dv[k] = -g[k];
        }
        gd = bc_la_dot(g, dv, nv);
        if (!(gd < BC_R(0.0))) { for (k = 0; k < nv; k++) dv[k] = -g[k]; gd = -gn * gn; }
        /* States of V and their change along dv (dynamics are linear). */
        {
            real_t zero[BC_NS] = { BC_R(0.0), BC_R(0.0) };
            rollout(p, zero, dv, ws->ds);
            rollout(p, s0, v, ws->s);
        }
        amax = max_step(p, ws);
        alpha = cfg->solver == BC_SOLVER_NEWTON ? BC_R(1.0) : cfg->ngd_alpha0;
        alpha = bc_min(alpha, cfg->ftb_tau * amax);
        for (ls = 0; ls < cfg->ls_max; ls++) {
            for (k = 0; k < nv; k++) vt[k] = v[k] + alpha * dv[k];
            ft = bc_mpc_cost(cfg, p, ws, s0, v_prev, vt);
            if (ft < BC_REAL_MAX && ft <= f + cfg->ls_c1 * alpha * gd) { accepted = 1; break; }
            alpha *= cfg->ls_beta;
        }
        if (!accepted) { code = BC_MPC_ZERO_CHANGE; break; }
        for (k = 0; k < nv; k++) v[k] = vt[k];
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
    /* ws->s must describe the returned V. */
    if (code != BC_MPC_DIVERGED) (void)bc_mpc_cost(cfg, p, ws, s0, v_prev, v);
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
