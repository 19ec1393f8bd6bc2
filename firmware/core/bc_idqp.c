#include "bc_idqp.h"

void bc_idqp_cfg_default(bc_idqp_cfg_t *c) {
    c->kp_h = BC_R(400.0); c->kd_h = BC_R(40.0);   /* 20 rad/s, critically damped */
    c->kp_t = BC_R(400.0); c->kd_t = BC_R(40.0);
    c->k_l = BC_R(10.0);
    c->w_h = BC_R(1000.0); c->w_t = BC_R(1000.0);
    c->w_l = BC_R(0.1); c->w_ua = BC_R(1.0);
    c->w_t_rec = BC_R(10.0); c->w_l_rec = BC_R(100.0); c->w_ua_rec = BC_R(1000.0);
    c->ua_fz_rec = BC_R(1.0);
    c->w_du = BC_R(1e-4);
    c->tau_max = BC_R(250.0);
    /* Margins below the real foot (mu 0.8, d_max 0.1 m) cover the bench's measurement of
     * f over a 1 ms step against the model's instant value. A 10 % CoP margin (0.09 m)
     * lost 18 % of RIST starts whose capture point sits near the toe; 2 % keeps them. */
    c->mu = BC_R(0.78);
    c->d_foot = BC_R(0.098);
    c->fz_min = BC_R(40.0);
    c->q_min[0] = BC_R(0.2);  c->q_max[0] = BC_R(1.8);
    c->q_min[1] = BC_R(0.2);  c->q_max[1] = BC_R(2.6);
    c->q_min[2] = BC_R(-2.0); c->q_max[2] = BC_R(0.6);
    c->q_margin = BC_R(0.05);
    c->t_stop = BC_R(0.1);
    c->jl_damp[0] = BC_R(1.0); c->jl_damp[1] = BC_R(1.0); c->jl_damp[2] = BC_R(1.4142135623730951);
    c->max_iter = 2 * BC_QP_MMAX;
}

void bc_idqp_ref_default(bc_idqp_ref_t *r) {
    int i;
    r->h_ref = BC_R(0.9); r->hd_ref = r->hdd_ref = BC_R(0.0);
    r->th_ref = BC_R(1.5707963267948966); r->thd_ref = r->thdd_ref = BC_R(0.0);
    r->lc_ref = r->lc_rate = r->ua_ref = BC_R(0.0);
    for (i = 0; i < BC_NQ; i++) r->u_prev[i] = BC_R(0.0);
    r->recover = BC_R(0.0);
    r->load_scale = BC_R(1.0);
    r->foot_scale = BC_R(1.0);
}

/* Adds w (row . x + b - a)^2 to 1/2 x^T G x + g^T x (G += 2 w r r^T, g += 2 w r (b - a)). */
static void add_task(bc_qp_t *qp, const real_t row[BC_NQ], real_t resid0, real_t w) {
    int i, j;
    for (i = 0; i < BC_NQ; i++) {
        for (j = 0; j < BC_NQ; j++) qp->G[i * BC_NQ + j] += BC_R(2.0) * w * row[i] * row[j];
        qp->g[i] += BC_R(2.0) * w * row[i] * resid0;
    }
}

/* Appends the constraint row . x >= d. */
static void add_row(bc_qp_t *qp, real_t r0, real_t r1, real_t r2, real_t d) {
    int k = qp->m;
    qp->C[k * BC_NQ + 0] = r0; qp->C[k * BC_NQ + 1] = r1; qp->C[k * BC_NQ + 2] = r2;
    qp->d[k] = d;
    qp->m++;
}

void bc_idqp_solve(const bc_idqp_cfg_t *cfg, const bc_model_t *model, const bc_kin_t *k,
                   const real_t q[BC_NQ], const real_t qd[BC_NQ], const bc_idqp_ref_t *ref,
                   bc_qp_t *qp, bc_idqp_out_t *out) {
    const real_t tol = BC_REAL_IS_FLOAT ? BC_R(1e-5) : BC_R(1e-9);
    /* The model's dynamics with the estimated load: D, H and the mass scale by k. */
    real_t ks = bc_clamp(ref->load_scale, BC_R(0.25), BC_R(4.0));
    real_t fs = bc_clamp(ref->foot_scale, BC_R(0.0), BC_R(1.0));
    real_t mt = ks * bc_model_total_mass(model);
    real_t dk[BC_NQ][BC_NQ], hk[BC_NQ];
    real_t ones[BC_NQ] = { BC_R(1.0), BC_R(1.0), BC_R(1.0) };
    real_t fz0, fx0, fzr[BC_NQ], fxr[BC_NQ];
    int i, j, attempt, err = BC_OK;
    real_t a = bc_clamp(ref->recover, BC_R(0.0), BC_R(1.0));
    real_t w_t = cfg->w_t + a * (cfg->w_t_rec - cfg->w_t);
    real_t w_l = cfg->w_l + a * (cfg->w_l_rec - cfg->w_l);
    real_t w_ua = cfg->w_ua + a * (cfg->w_ua_rec - cfg->w_ua);
    out->flags = 0u;
    out->iters = 0;
    for (i = 0; i < BC_NQ; i++) {
        hk[i] = ks * k->h[i];
        for (j = 0; j < BC_NQ; j++) dk[i][j] = ks * k->d[i][j];
    }

    /* Ground force f = m (Jc qdd + Jc_dot qd + g z) = fr qdd + f0. */
    for (j = 0; j < BC_NQ; j++) { fxr[j] = mt * k->jc[0][j]; fzr[j] = mt * k->jc[1][j]; }
    fx0 = mt * k->jcdqd[0];
    fz0 = mt * (k->jcdqd[1] + model->g);

    qp->n = BC_NQ;
    for (i = 0; i < BC_NQ * BC_NQ; i++) qp->G[i] = BC_R(0.0);
    for (i = 0; i < BC_NQ; i++) qp->g[i] = BC_R(0.0);
    add_task(qp, k->jc[1], k->jcdqd[1] - (ref->hdd_ref + cfg->kp_h * (ref->h_ref - k->com[1])
             + cfg->kd_h * (ref->hd_ref - k->comd[1])), cfg->w_h);
    add_task(qp, ones, -(ref->thdd_ref + cfg->kp_t * (ref->th_ref - k->th[2])
             + cfg->kd_t * (ref->thd_ref - k->thd[2])), w_t);
    add_task(qp, k->al, k->aldqd - (cfg->k_l * (ref->lc_ref - k->lc) + ref->lc_rate), w_l);
    {
        /* In recovery the planned ankle torque (at f_z = m g) is a CoP: the target is
         * ua_ref f_z / (m g), f_z linear in qdd, so a push up buys toe/heel torque. */
        real_t s = a * cfg->ua_fz_rec * ref->ua_ref / (mt * model->g), row[BC_NQ];
        for (j = 0; j < BC_NQ; j++) row[j] = dk[0][j] + s * fzr[j];
        add_task(qp, row, hk[0] + ref->ua_ref * (BC_R(1.0) - a * cfg->ua_fz_rec) + s * fz0,
                 w_ua);
    }
    for (i = 0; i < BC_NQ; i++) add_task(qp, dk[i], hk[i] - ref->u_prev[i], cfg->w_du);


    for (attempt = 0; attempt < 3; attempt++) {
        qp->m = 0;
        for (i = 0; i < BC_NQ; i++) {  /* -tau_max <= D_i qdd + H_i <= tau_max */
            add_row(qp, -dk[i][0], -dk[i][1], -dk[i][2], hk[i] - cfg->tau_max);
            add_row(qp, dk[i][0], dk[i][1], dk[i][2], -cfg->tau_max - hk[i]);
        }
        if (attempt < 2) {
            real_t mu = fs * cfg->mu, df = fs * cfg->d_foot;
            add_row(qp, fzr[0], fzr[1], fzr[2], cfg->fz_min - fz0);
            /* mu f_z -+ f_x >= 0 */
            add_row(qp, mu * fzr[0] - fxr[0], mu * fzr[1] - fxr[1], mu * fzr[2] - fxr[2], fx0 - mu * fz0);
            add_row(qp, mu * fzr[0] + fxr[0], mu * fzr[1] + fxr[1], mu * fzr[2] + fxr[2], -fx0 - mu * fz0);
            /* d f_z -+ tau_ankle >= 0, tau_ankle = D_0 qdd + H_0 */
            add_row(qp, df * fzr[0] - dk[0][0], df * fzr[1] - dk[0][1], df * fzr[2] - dk[0][2],
                    hk[0] - df * fz0);
            add_row(qp, df * fzr[0] + dk[0][0], df * fzr[1] + dk[0][1], df * fzr[2] + dk[0][2],
                    -hk[0] - df * fz0);
        }
        if (attempt < 1) {
            /* q + c qd T + qdd T^2/2 stays within [q_min + margin, q_max - margin]. */
            real_t t = cfg->t_stop, c2 = BC_R(2.0) / (t * t);
            for (i = 0; i < BC_NQ; i++) {
                real_t vt = cfg->jl_damp[i] * t;
                real_t hi = c2 * (cfg->q_max[i] - cfg->q_margin - q[i] - qd[i] * vt);
                real_t lo = c2 * (cfg->q_min[i] + cfg->q_margin - q[i] - qd[i] * vt);
                add_row(qp, i == 0 ? BC_R(-1.0) : BC_R(0.0), i == 1 ? BC_R(-1.0) : BC_R(0.0),
                        i == 2 ? BC_R(-1.0) : BC_R(0.0), -hi);
                add_row(qp, i == 0 ? BC_R(1.0) : BC_R(0.0), i == 1 ? BC_R(1.0) : BC_R(0.0),
                        i == 2 ? BC_R(1.0) : BC_R(0.0), lo);
            }
        }
        err = bc_qp_solve(qp, cfg->max_iter, tol);
        out->iters += qp->iters;
        if (err == BC_OK) break;
        out->flags |= attempt == 0 ? BC_IDQP_F_DROP_JL : BC_IDQP_F_DROP_FOOT;
    }
    out->err = err;
    if (err != BC_OK) out->flags |= BC_IDQP_F_FAILED;
    for (i = 0; i < BC_NQ; i++) {
        real_t u = hk[i];
        for (j = 0; j < BC_NQ; j++) u += dk[i][j] * qp->x[j];
        out->qdd[i] = qp->x[i];
        /* Final guard: never out of limits, never NaN. */
        out->tau[i] = bc_isfinite(u) ? bc_clamp(u, -cfg->tau_max, cfg->tau_max) : BC_R(0.0);
    }
    out->f[0] = fx0 + fxr[0] * qp->x[0] + fxr[1] * qp->x[1] + fxr[2] * qp->x[2];
    out->f[1] = fz0 + fzr[0] * qp->x[0] + fzr[1] * qp->x[1] + fzr[2] * qp->x[2];
}
