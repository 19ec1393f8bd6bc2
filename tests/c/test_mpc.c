#include "bc_test.h"
#include "bc_mpc.h"
#include "bc_la.h"

#define TOL_REL (BC_REAL_IS_FLOAT ? 2e-2 : 1e-5)

static bc_mpc_cfg_t cfg;
static bc_mpc_prob_t prob;
static bc_mpc_ws_t ws;

static void setup(int horizon) {
    bc_mpc_cfg_default(&cfg);
    cfg.horizon = horizon;
    BC_CHECK(bc_mpc_setup(&cfg, BC_R(40.0), BC_R(9.81), BC_R(0.9), &prob) == BC_OK);
    ws.zeta_eff = prob.zeta;
}

/* ZOH discretisation against expm by a long Taylor series in double. */
static void test_alip_expm(void) {
    bc_alip_t a;
    double A[2][2], E[2][2] = { { 1, 0 }, { 0, 1 } }, T[2][2] = { { 1, 0 }, { 0, 1 } };
    double I[2][2] = { { 0.05, 0 }, { 0, 0.05 } }, mz = 40.0 * 0.9, dt = 0.05;
    int n, r, c;
    bc_alip_discretize(BC_R(40.0), BC_R(9.81), BC_R(0.9), BC_R(0.05), BC_DISC_ZOH, &a);
    A[0][0] = 0; A[0][1] = 1.0 / mz; A[1][0] = 40.0 * 9.81; A[1][1] = 0;
    for (n = 1; n < 30; n++) {  /* T = (A dt)^n / n!;  I += T dt / (n+1) */
        double U[2][2];
        for (r = 0; r < 2; r++) for (c = 0; c < 2; c++)
            U[r][c] = (T[r][0] * A[0][c] + T[r][1] * A[1][c]) * dt / n;
        for (r = 0; r < 2; r++) for (c = 0; c < 2; c++) {
            T[r][c] = U[r][c]; E[r][c] += U[r][c]; I[r][c] += U[r][c] * dt / (n + 1);
        }
    }
    for (r = 0; r < 2; r++) for (c = 0; c < 2; c++)
        BC_CHECK_NEAR(a.ad[r][c], E[r][c], 1e-5 * (1.0 + fabs(E[r][c])));
    /* Bd = (int expm) B, B = [[-1/mz, 0], [0, 1]] */
    for (r = 0; r < 2; r++) {
        BC_CHECK_NEAR(a.bd[r][0], -I[r][0] / mz, 1e-5 * (1.0 + fabs(I[r][0] / mz)));
        BC_CHECK_NEAR(a.bd[r][1], I[r][1], 1e-5 * (1.0 + fabs(I[r][1])));
    }
    /* Modified Euler is second order: close to ZOH at this dt, not equal. */
    bc_alip_discretize(BC_R(40.0), BC_R(9.81), BC_R(0.9), BC_R(0.05), BC_DISC_EULER, &a);
    BC_CHECK_NEAR(a.ad[0][0], E[0][0], 2e-3);
    BC_CHECK(fabs((double)a.ad[0][0] - E[0][0]) > 1e-6);
}

static void random_point(unsigned *seed, real_t s0[2], real_t vp[2], real_t *v, int n) {
    int k;
    s0[0] = (real_t)bc_test_uniform(seed, -0.03, 0.03);
    s0[1] = (real_t)bc_test_uniform(seed, -2.0, 2.0);
    vp[0] = (real_t)bc_test_uniform(seed, -2.0, 2.0);
    vp[1] = (real_t)bc_test_uniform(seed, -10.0, 10.0);
    bc_mpc_guess(&cfg, &prob, &ws, s0);
    for (k = 0; k < n; k++) {
        v[2 * k] = BC_R(0.5) * ws.v[k][0] + prob.vmax[0] * (real_t)bc_test_uniform(seed, -0.3, 0.3);
        v[2 * k + 1] = ws.v[k][1] + (real_t)bc_test_uniform(seed, -1.0, 1.0);
    }
}

/* Central differences of the cost (in double builds, of the double cost). */
static void test_grad_hess_fd(void) {
    static real_t v[2 * BC_P_MAX], g[2 * BC_P_MAX], gp[2 * BC_P_MAX], gm[2 * BC_P_MAX];
    static real_t h[4 * BC_P_MAX * BC_P_MAX];
    real_t s0[2], vp[2];
    unsigned seed = 12345u;
    int trial, n = 8, nv = 16, i, j;
    setup(n);
    for (trial = 0; trial < 5; trial++) {
        double eps = BC_REAL_IS_FLOAT ? 1e-2 : 1e-5;
        random_point(&seed, s0, vp, v, n);
        BC_CHECK(bc_mpc_cost(&cfg, &prob, &ws, s0, vp, v) < BC_REAL_MAX);
        bc_mpc_grad(&cfg, &prob, &ws, s0, vp, v, g);
        bc_mpc_hessian(&cfg, &prob, &ws, s0, v, h);
        for (i = 0; i < nv; i++) {
            real_t save = v[i];
            double fp, fm, fd;
            v[i] = save + (real_t)eps; fp = bc_mpc_cost(&cfg, &prob, &ws, s0, vp, v);
            bc_mpc_grad(&cfg, &prob, &ws, s0, vp, v, gp);
            v[i] = save - (real_t)eps; fm = bc_mpc_cost(&cfg, &prob, &ws, s0, vp, v);
            bc_mpc_grad(&cfg, &prob, &ws, s0, vp, v, gm);
            v[i] = save;
            fd = (fp - fm) / (2 * eps);
            BC_CHECK_NEAR(g[i], fd, TOL_REL * (1.0 + fabs(fd)));
            for (j = 0; j < nv; j++) {
                double hd = ((double)gp[j] - (double)gm[j]) / (2 * eps);
                BC_CHECK_NEAR(h[j * nv + i], hd, TOL_REL * (1.0 + fabs(hd)));
            }
        }
        for (i = 0; i < nv; i++)
            for (j = 0; j < nv; j++) BC_CHECK_NEAR(h[i * nv + j], h[j * nv + i], 1e-6 * (1.0 + fabs((double)h[i * nv + j])));
    }
}

/* The Riccati direction equals the dense Cholesky Newton step -H^-1 g. */
static void test_newton_dir_dense(void) {
    static real_t v[2 * BC_P_MAX], g[2 * BC_P_MAX], h[4 * BC_P_MAX * BC_P_MAX];
    real_t s0[2], vp[2];
    unsigned seed = 777u;
    int trial, n = 20, nv = 40, i, k;
    setup(n);
    for (trial = 0; trial < 3; trial++) {
        random_point(&seed, s0, vp, v, n);
        for (k = 0; k < n; k++) { ws.v[k][0] = v[2 * k]; ws.v[k][1] = v[2 * k + 1]; }
        bc_mpc_grad(&cfg, &prob, &ws, s0, vp, v, g);  /* also leaves ws.s = states of V */
        BC_CHECK(bc_mpc_newton_dir(&cfg, &prob, &ws, vp, BC_R(0.0)) == BC_OK);
        bc_mpc_hessian(&cfg, &prob, &ws, s0, v, h);
        BC_CHECK(bc_la_chol(h, nv) == BC_OK);
        bc_la_chol_solve(h, nv, g);
        for (i = 0; i < nv; i++)
            BC_CHECK_NEAR((&ws.dv[0][0])[i], -g[i], (BC_REAL_IS_FLOAT ? 5e-2 : 1e-7) * (1.0 + fabs((double)g[i])));
    }
}

static void test_break_codes(void) {
    bc_mpc_result_t r;
    real_t s0[2] = { BC_R(0.0), BC_R(0.0) }, vp[2] = { BC_R(0.0), BC_R(0.0) };
    volatile real_t zero = BC_R(0.0);
    int k;
    setup(20);
    /* 0: at the reference with zero input the cost is zero. */
    for (k = 0; k < 20; k++) ws.v[k][0] = ws.v[k][1] = BC_R(0.0);
    ws.valid = 1;
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 1, 10, &r);
    BC_CHECK(r.code == BC_MPC_ZERO_COST);
    BC_CHECK(r.iters == 0);
    /* 1: FOOC from a perturbed state with a generous cap. */
    s0[0] = BC_R(0.01); s0[1] = BC_R(1.0);
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, 30, &r);
    BC_CHECK(r.code == BC_MPC_FOOC);
    BC_CHECK(r.grad_norm < cfg.eps_grad);
    BC_CHECK(r.flags & BC_MPC_F_COLD);
    /* -1: a cap of one iteration from the cold guess. */
    s0[0] = BC_R(0.02); s0[1] = BC_R(-2.0);
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, 1, &r);
    BC_CHECK(r.code == BC_MPC_MAXITER);
    BC_CHECK(r.iters == 1);
    /* 2: a huge step threshold makes the first step "no change". */
    cfg.eps_step = BC_R(1e6);
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, 10, &r);
    BC_CHECK(r.code == BC_MPC_ZERO_CHANGE);
    cfg.eps_step = BC_R(1e-10);
    /* -2: NaN state. */
    s0[0] = zero / zero;
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, 10, &r);
    BC_CHECK(r.code == BC_MPC_DIVERGED);
    BC_CHECK(r.v0[0] == BC_R(0.0) && r.v0[1] == BC_R(0.0));
}

/* A start beyond the capture limit is relaxed, never NaN. */
static void test_infeasible_start(void) {
    bc_mpc_result_t r;
    real_t s0[2], vp[2] = { BC_R(0.0), BC_R(0.0) };
    setup(20);
    s0[0] = BC_R(0.15); s0[1] = BC_R(5.0);   /* capture point far beyond the toe */
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, 30, &r);
    BC_CHECK(r.flags & BC_MPC_F_RELAXED);
    BC_CHECK(r.code >= BC_MPC_MAXITER);
    BC_CHECK(bc_isfinite(r.v0[0]) && bc_isfinite(r.v0[1]));
    BC_CHECK(bc_fabs(r.v0[1]) < prob.vmax[1] && bc_fabs(r.v0[0]) < prob.vmax[0]);
    BC_CHECK(r.v0[1] < BC_R(0.0));  /* pushes back against the forward fall */
}

/* Cold solves over random capturable states converge (FOOC) within the cold cap. */
static void test_cold_converges(void) {
    bc_mpc_result_t r;
    real_t s0[2], vp[2] = { BC_R(0.0), BC_R(0.0) };
    unsigned seed = 4242u;
    int trial, n_ok = 0, max_it = 0;
    setup(20);
    for (trial = 0; trial < 50; trial++) {
        real_t y;
        do {
            s0[0] = (real_t)bc_test_uniform(&seed, -0.1, 0.1);
            s0[1] = (real_t)bc_test_uniform(&seed, -12.0, 12.0);
            y = prob.c[0] * s0[0] + prob.c[1] * s0[1];
        } while (bc_fabs(y) > BC_R(0.8) * prob.zeta);
        bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, cfg.max_iter_cold, &r);
        if (r.code == BC_MPC_FOOC || r.code == BC_MPC_ZERO_CHANGE) n_ok++;
        if (r.iters > max_it) max_it = r.iters;
    }
    BC_CHECK(n_ok == 50);
    printf("  cold solves: %d/50 converged, max %d iterations\n", n_ok, max_it);
}

/* NGD decreases the cost and keeps feasibility. */
static void test_ngd(void) {
    bc_mpc_result_t r;
    real_t s0[2] = { BC_R(0.01), BC_R(1.0) }, vp[2] = { BC_R(0.0), BC_R(0.0) }, f0;
    setup(10);
    cfg.solver = BC_SOLVER_NGD;
    bc_mpc_guess(&cfg, &prob, &ws, s0);
    f0 = bc_mpc_cost(&cfg, &prob, &ws, s0, vp, &ws.v[0][0]);
    ws.valid = 1;
    bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 1, 50, &r);
    BC_CHECK(r.cost < f0);
    BC_CHECK(r.code != BC_MPC_DIVERGED);
}

/* The cost by its definition (docs/mpc_cost.md) in double with libm's log, from V's
 * rollout in double: the reference for the core's product-of-arguments barrier sum. */
static double cost_ref(const real_t s0[2], const real_t vp[2], const real_t *v, int n) {
    const bc_alip_t *a = &prob.alip;
    double s[2] = { (double)s0[0], (double)s0[1] }, u[2] = { (double)vp[0], (double)vp[1] };
    double f = 0.0, z = (double)ws.zeta_eff;
    int k, i;
    for (k = 0; k < n; k++) {
        double x = (double)v[2 * k], l = (double)v[2 * k + 1], y, sn0, sn1;
        for (i = 0; i < 2; i++) {
            double vi = i == 0 ? x : l, b = (double)prob.vmax[i];
            f += (double)cfg.w_d[i] * (vi - u[i]) * (vi - u[i]);
            f += (double)cfg.w_v2 * (log(b * b) - log(b * b - vi * vi));
        }
        sn0 = (double)a->ad[0][0] * s[0] + (double)a->ad[0][1] * s[1] + (double)a->bd[0][0] * x
            + (double)a->bd[0][1] * l;
        sn1 = (double)a->ad[1][0] * s[0] + (double)a->ad[1][1] * s[1] + (double)a->bd[1][0] * x
            + (double)a->bd[1][1] * l;
        s[0] = sn0; s[1] = sn1; u[0] = x; u[1] = l;
        y = (double)prob.c[0] * s[0] + (double)prob.c[1] * s[1];
        f += (double)cfg.w_s[0] * s[0] * s[0] + (double)cfg.w_s[1] * s[1] * s[1];
        f += (double)cfg.w_cp * (log(z * z) - log(z * z - y * y));
    }
    return f;
}

/* Issue 15 item 4: one cost function. The line search's cost (bc_mpc_cost_along, from
 * s + alpha ds without a rollout) is bc_mpc_cost's function: equal to the bit at
 * alpha = 0, equal to round-off at a step, +inf past the barrier like bc_mpc_cost; and
 * both agree with the definition evaluated in double with libm's log (the core sums the
 * barrier logs as one log of the product of their arguments). Inputs pushed to 0.999 of
 * their bounds put barrier arguments near 2e-3. */
static void test_cost_one_definition(void) {
    static real_t v[2 * BC_P_MAX], g[2 * BC_P_MAX], vt[2 * BC_P_MAX];
    real_t s0[2], vp[2];
    unsigned seed = 9091u;
    int trial, n = 20, i, k, n_feas = 0;
    double worst_ref = 0.0;
    setup(n);
    for (trial = 0; trial < 30; trial++) {
        real_t f0, fa, ft, alphas[3] = { BC_R(0.5), BC_R(0.125), BC_R(1.0) };
        double fr;
        int j;
        random_point(&seed, s0, vp, v, n);
        if (trial % 4 == 3) v[2 * (trial % n) + 1] = BC_R(0.999) * prob.vmax[1];
        for (k = 0; k < n; k++) { ws.v[k][0] = v[2 * k]; ws.v[k][1] = v[2 * k + 1]; }
        f0 = bc_mpc_cost(&cfg, &prob, &ws, s0, vp, v);
        if (!(f0 < BC_REAL_MAX)) continue;   /* a random point beyond the capture barrier */
        n_feas++;
        fr = cost_ref(s0, vp, v, n);
        worst_ref = fmax(worst_ref, fabs((double)f0 - fr) / fabs(fr));
        BC_CHECK_NEAR(f0, fr, (BC_REAL_IS_FLOAT ? 2e-6 : 1e-13) * fabs(fr));
        bc_mpc_grad(&cfg, &prob, &ws, s0, vp, v, g);
        BC_CHECK(bc_mpc_newton_dir(&cfg, &prob, &ws, vp, BC_R(0.0)) == BC_OK);
        fa = bc_mpc_cost_along(&cfg, &prob, &ws, vp, BC_R(0.0));
        BC_CHECK(fa == f0);
        for (j = 0; j < 3; j++) {
            for (i = 0; i < 2 * n; i++) vt[i] = v[i] + alphas[j] * (&ws.dv[0][0])[i];
            fa = bc_mpc_cost_along(&cfg, &prob, &ws, vp, alphas[j]);
            ft = bc_mpc_cost(&cfg, &prob, &ws, s0, vp, vt);   /* rollout: ws.s moves */
            BC_CHECK((fa < BC_REAL_MAX) == (ft < BC_REAL_MAX));
            if (fa < BC_REAL_MAX && ft < BC_REAL_MAX)
                BC_CHECK_NEAR(fa, ft, (BC_REAL_IS_FLOAT ? 1e-5 : 1e-12) * fabs((double)ft));
            (void)bc_mpc_cost(&cfg, &prob, &ws, s0, vp, v);    /* ws.s back to V's */
        }
        /* Past the nearest bound along dV both are +inf. */
        for (i = 0; i < 2 * n; i++) vt[i] = v[i] + BC_R(1e3) * (&ws.dv[0][0])[i];
        BC_CHECK(bc_mpc_cost_along(&cfg, &prob, &ws, vp, BC_R(1e3)) == BC_REAL_MAX);
        BC_CHECK(bc_mpc_cost(&cfg, &prob, &ws, s0, vp, vt) == BC_REAL_MAX);
    }
    BC_CHECK(n_feas >= 15);
    printf("  cost vs libm double definition: %d points, worst relative difference %.2e\n",
           n_feas, worst_ref);
}

const bc_test_case_t bc_tests_mpc[] = {
    {"alip_expm", test_alip_expm}, {"grad_hess_fd", test_grad_hess_fd},
    {"newton_dir_dense", test_newton_dir_dense}, {"break_codes", test_break_codes},
    {"infeasible_start", test_infeasible_start}, {"cold_converges", test_cold_converges},
    {"ngd", test_ngd}, {"cost_one_definition", test_cost_one_definition} };
const int bc_tests_mpc_count = 8;
