#include "bc_test.h"
#include "bc_qp.h"
#include "bc_idqp.h"

#define KKT_TOL (BC_REAL_IS_FLOAT ? 2e-3 : 1e-7)

/* KKT of min 1/2 x'Gx + g'x s.t. Cx >= d at (x, lam), relative to the problem's scale. */
static void check_kkt(const bc_qp_t *qp) {
    int n = qp->n, m = qp->m, i, j;
    double scale = 1.0;
    for (i = 0; i < n * n; i++) scale = fmax(scale, fabs((double)qp->G[i]));
    for (i = 0; i < n; i++) {  /* stationarity: G x + g - C^T lam = 0 */
        double r = (double)qp->g[i];
        for (j = 0; j < n; j++) r += (double)qp->G[i * n + j] * (double)qp->x[j];
        for (j = 0; j < m; j++) r -= (double)qp->C[j * n + i] * (double)qp->lam[j];
        BC_CHECK_NEAR(r, 0.0, KKT_TOL * scale * (1.0 + fabs((double)qp->x[i])));
    }
    for (j = 0; j < m; j++) {
        double s = -(double)qp->d[j];
        for (i = 0; i < n; i++) s += (double)qp->C[j * n + i] * (double)qp->x[i];
        BC_CHECK(s >= -KKT_TOL * (1.0 + fabs((double)qp->d[j])));       /* primal */
        BC_CHECK(qp->lam[j] >= BC_R(0.0));                                /* dual */
        BC_CHECK_NEAR(s * (double)qp->lam[j], 0.0, KKT_TOL * scale * (1.0 + fabs((double)qp->d[j])));
    }
}

/* Random strictly convex problems, feasible by construction (d = C x0 - slack). */
static void test_qp_random_kkt(void) {
    static bc_qp_t qp;
    unsigned seed = 99u;
    int trial, i, j, k, n_active_seen = 0;
    for (trial = 0; trial < 200; trial++) {
        real_t a[9], x0[3];
        qp.n = 3;
        qp.m = 1 + (int)(bc_test_rand(&seed) * 19.0);
        for (i = 0; i < 9; i++) a[i] = (real_t)bc_test_uniform(&seed, -1.0, 1.0);
        for (i = 0; i < 3; i++)
            for (j = 0; j < 3; j++) {
                real_t s = i == j ? BC_R(0.5) : BC_R(0.0);
                for (k = 0; k < 3; k++) s += a[i * 3 + k] * a[j * 3 + k];
                qp.G[i * 3 + j] = s;
            }
        for (i = 0; i < 3; i++) {
            qp.g[i] = (real_t)bc_test_uniform(&seed, -5.0, 5.0);
            x0[i] = (real_t)bc_test_uniform(&seed, -1.0, 1.0);
        }
        for (j = 0; j < qp.m; j++) {
            real_t s = BC_R(0.0);
            for (i = 0; i < 3; i++) { qp.C[j * 3 + i] = (real_t)bc_test_uniform(&seed, -1.0, 1.0); s += qp.C[j * 3 + i] * x0[i]; }
            qp.d[j] = s - (real_t)bc_test_uniform(&seed, 0.0, 0.5);
        }
        BC_CHECK(bc_qp_solve(&qp, 40, BC_REAL_IS_FLOAT ? BC_R(1e-5) : BC_R(1e-10)) == BC_OK);
        check_kkt(&qp);
        n_active_seen += qp.n_active > 0;
    }
    BC_CHECK(n_active_seen > 100);  /* the constraints mattered */
}

static void test_qp_infeasible(void) {
    static bc_qp_t qp;
    qp.n = 1; qp.m = 2;
    qp.G[0] = BC_R(1.0); qp.g[0] = BC_R(0.0);
    qp.C[0] = BC_R(1.0); qp.d[0] = BC_R(1.0);     /* x >= 1 */
    qp.C[1] = BC_R(-1.0); qp.d[1] = BC_R(0.0);    /* x <= 0 */
    BC_CHECK(bc_qp_solve(&qp, 10, BC_R(1e-6)) == BC_ERR_INFEASIBLE);
    qp.G[0] = BC_R(-1.0);
    BC_CHECK(bc_qp_solve(&qp, 10, BC_R(1e-6)) == BC_ERR_NOT_PD);
}

/* ID-QP references: height h (m), torso th (rad), planned ankle torque ua (N m), no L_c,
 * rates or accelerations; the previous torques are the bias (gravity) torques. */
static void idqp_ref(bc_idqp_ref_t *ref, const bc_kin_t *k, real_t h, real_t th, real_t ua,
                     real_t recover) {
    int i;
    bc_idqp_ref_default(ref);
    ref->h_ref = h; ref->th_ref = th; ref->lc_ref = BC_R(0.0);
    ref->lc_rate = BC_R(0.0); ref->ua_ref = ua;
    ref->hd_ref = ref->hdd_ref = ref->thd_ref = ref->thdd_ref = BC_R(0.0);
    for (i = 0; i < 3; i++) ref->u_prev[i] = k->h[i];
    ref->recover = recover;
}

/* The ID-QP at a perturbed stance: KKT, torque and foot constraints met. */
static void test_idqp_kkt(void) {
    static bc_qp_t qp;
    bc_model_t m;
    bc_idqp_cfg_t cfg;
    bc_kin_t k;
    bc_idqp_ref_t ref;
    bc_idqp_out_t o;
    real_t q[3], qd[3];
    unsigned seed = 5u;
    int trial, i;
    bc_model_default(&m);
    bc_idqp_cfg_default(&cfg);
    for (trial = 0; trial < 50; trial++) {
        real_t mt = bc_model_total_mass(&m);
        BC_CHECK(bc_model_stance(&m, BC_R(0.9), q) == BC_OK);
        for (i = 0; i < 3; i++) { q[i] += (real_t)bc_test_uniform(&seed, -0.1, 0.1); qd[i] = (real_t)bc_test_uniform(&seed, -0.5, 0.5); }
        bc_model_eval(&m, q, qd, &k);
        idqp_ref(&ref, &k, BC_R(0.9), BC_R(1.5707963),
                 (real_t)bc_test_uniform(&seed, -30.0, 30.0), BC_R(0.0));
        bc_idqp_solve(&cfg, &m, &k, q, qd, &ref, &qp, &o);
        BC_CHECK(o.err == BC_OK);
        check_kkt(&qp);
        for (i = 0; i < 3; i++) BC_CHECK(bc_fabs(o.tau[i]) <= cfg.tau_max);
        if (!(o.flags & BC_IDQP_F_DROP_FOOT)) {
            BC_CHECK(o.f[1] >= cfg.fz_min - BC_R(1e-2));
            BC_CHECK(bc_fabs(o.f[0]) <= cfg.mu * o.f[1] + BC_R(1e-2));
            BC_CHECK(bc_fabs(o.tau[0]) <= cfg.d_foot * o.f[1] + BC_R(1e-2));
        }
        (void)mt;
    }
}

/* Recovery: the ankle target is a CoP, so with ua_fz_rec = 1 the realised ankle torque is
 * -ua_ref f_z / (m g) while the height task accelerates the COM up (f_z > m g); with 0
 * it is -ua_ref. */
static void test_idqp_cop_target(void) {
    static bc_qp_t qp;
    bc_model_t m;
    bc_idqp_cfg_t cfg;
    bc_kin_t k;
    bc_idqp_ref_t ref;
    bc_idqp_out_t o;
    real_t q[3], qd[3] = { BC_R(0.0), BC_R(0.0), BC_R(0.0) }, mg;
    int on;
    bc_model_default(&m);
    mg = bc_model_total_mass(&m) * m.g;
    BC_CHECK(bc_model_stance(&m, BC_R(0.9), q) == BC_OK);
    bc_model_eval(&m, q, qd, &k);
    for (on = 0; on <= 1; on++) {
        bc_idqp_cfg_default(&cfg);
        cfg.ua_fz_rec = (real_t)on;
        idqp_ref(&ref, &k, BC_R(0.93), k.th[2], BC_R(-30.0), BC_R(1.0));
        bc_idqp_solve(&cfg, &m, &k, q, qd, &ref, &qp, &o);
        BC_CHECK(o.err == BC_OK && o.flags == 0u);
        BC_CHECK(o.f[1] > BC_R(1.1) * mg);
        /* ua_ref is about +y on the robot: the ankle joint torque is -ua_ref */
        if (on) BC_CHECK(bc_fabs(o.tau[0] + ref.ua_ref * o.f[1] / mg) < BC_R(0.3));
        else BC_CHECK(bc_fabs(o.tau[0] + ref.ua_ref) < BC_R(0.3));
        BC_CHECK(bc_fabs(o.tau[0]) <= cfg.d_foot * o.f[1] + BC_R(1e-2));
    }
}

/* The joint-limit bound: the hip 0.3 rad from its margin, closing at 4 rad/s, with the
 * torso task pulling it on. The solution keeps q + c qd T + qdd T^2/2 at the bound for
 * the hip's c (sqrt 2 by default: it brakes at -53 rad/s^2 where the seed's c = 1 asks
 * for -20, which overshoots by about the margin). */
static void test_idqp_hip_limit_damped(void) {
    static bc_qp_t qp;
    bc_model_t m;
    bc_idqp_cfg_t cfg;
    bc_kin_t k;
    bc_idqp_ref_t ref;
    bc_idqp_out_t o;
    real_t q[3], qd[3] = { BC_R(0.0), BC_R(0.0), BC_R(4.0) }, qdd[2];
    int c;
    bc_model_default(&m);
    BC_CHECK(bc_model_stance(&m, BC_R(0.9), q) == BC_OK);
    for (c = 0; c < 2; c++) {
        real_t t, bound;
        bc_idqp_cfg_default(&cfg);
        if (c == 0) cfg.jl_damp[2] = BC_R(1.0);
        BC_CHECK_NEAR(cfg.jl_damp[1], 1.0, 1e-12);   /* the knee keeps the seed's form */
        q[2] = cfg.q_max[2] - cfg.q_margin - BC_R(0.3);
        bc_model_eval(&m, q, qd, &k);
        idqp_ref(&ref, &k, BC_R(0.9), k.th[2] + BC_R(0.5), BC_R(0.0), BC_R(1.0));
        bc_idqp_solve(&cfg, &m, &k, q, qd, &ref, &qp, &o);
        BC_CHECK(o.err == BC_OK && !(o.flags & BC_IDQP_F_DROP_JL));
        t = cfg.t_stop;
        bound = BC_R(2.0) / (t * t) * (cfg.q_max[2] - cfg.q_margin - q[2] - cfg.jl_damp[2] * qd[2] * t);
        BC_CHECK_NEAR(o.qdd[2], bound, (BC_REAL_IS_FLOAT ? 1e-2 : 1e-6) * (1.0 + fabs((double)bound)));
        qdd[c] = o.qdd[2];
    }
    BC_CHECK_NEAR(qdd[0], -20.0, (BC_REAL_IS_FLOAT ? 1e-2 : 1e-6) * 20.0);
    BC_CHECK(qdd[1] < BC_R(-50.0));
}

const bc_test_case_t bc_tests_qp[] = {
    {"random_kkt", test_qp_random_kkt}, {"infeasible", test_qp_infeasible},
    {"idqp_kkt", test_idqp_kkt}, {"idqp_cop_target", test_idqp_cop_target},
    {"idqp_hip_limit_damped", test_idqp_hip_limit_damped} };
const int bc_tests_qp_count = 5;
