/* Host timing harness of the firmware core (SPEC section 10), one binary per precision.
 *
 *   bench_core [--cpu N] [--warmup N] [--reps N] [--P LIST] --states FILE
 *              [--inputs FILE] [--replay-reps N] [--qps-in FILE] [--qps-out FILE]
 *              [--qp-reps N] --out FILE.json
 *
 * Sections of the JSON written to --out:
 *  - mpc_cold.P<n>: bc_mpc_solve from the feedback-rollout guess (bc_mpc_guess inside the
 *    solve, warm = 0), v_prev = 0, cap max_iter_cold, over the states of --states
 *    (lines "x_c L"), each solved --reps times after --warmup untimed rounds.
 *  - replay: the recorded closed-loop inputs of --inputs (see run_bench.py) fed through
 *    bc_ctrl_step. Pass A times the MPC region (bc_ctrl_mpc_step: shift + warm-started
 *    solve + publish) and the ID-QP region (bc_idqp_solve) through the core's region
 *    markers (BC_WCET_MARKS, defined here as clock reads); pass B times the whole tick
 *    with the markers switched off. The replayed torques are compared with the recorded
 *    ones (the double build reproduces the run).
 *  - qp: bc_qp_solve alone on the ID-QPs of the replay (a sample is written to --qps-out
 *    for the Python peers) and on those of --qps-in.
 * Durations are CLOCK_MONOTONIC wall time of single calls, process pinned to one CPU. */
#include "bench_util.h"
#include "bc_ctrl.h"
#include "bc_marks.h"

#ifndef BC_WCET_MARKS
#error "bench_core needs the core built with -DBC_WCET_MARKS"
#endif

/* ---- region markers: clock reads while g_marks is set ---- */
enum { R_MPC0, R_MPC1, R_ID0, R_ID1, R_N };
static volatile int g_marks;
static uint64_t g_t[R_N];
static int g_hit[R_N];
#define MARK_FN(name, idx) \
    void bc_mark_##name(void) { if (g_marks) { g_t[idx] = bench_now_ns(); g_hit[idx] = 1; } }
MARK_FN(mpc_begin, R_MPC0)
MARK_FN(mpc_end, R_MPC1)
MARK_FN(idqp_begin, R_ID0)
MARK_FN(idqp_end, R_ID1)
void bc_mark_tick_begin(void) {}
void bc_mark_tick_end(void) {}
void bc_mark_est_begin(void) {}
void bc_mark_est_end(void) {}

/* ---- inputs ---- */
typedef struct { bc_input_t in; double tau_rec[BC_NQ]; int run_start; } tick_t;
typedef struct { int n, m; double G[9], g[3], C[BC_QP_MMAX * 3], d[BC_QP_MMAX]; } qpd_t;

static double *read_states(const char *path, int *n_out) {
    FILE *f = fopen(path, "r");
    double *s = NULL, x, l;
    int n = 0, cap = 0;
    char line[256];
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    while (fgets(line, sizeof line, f)) {
        if (line[0] == '#' || sscanf(line, "%lf %lf", &x, &l) != 2) continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 256;
            s = (double *)realloc(s, 2 * (size_t)cap * sizeof *s);
        }
        s[2 * n] = x; s[2 * n + 1] = l; n++;
    }
    fclose(f);
    *n_out = n;
    return s;
}

/* Lines: "R" starts a run; else
 * seq t_us q0 q1 q2 qd0 qd1 qd2 h_ref th_ref enable tau0 tau1 tau2 (tau: recorded output). */
static tick_t *read_inputs(const char *path, int *n_out) {
    FILE *f = fopen(path, "r");
    tick_t *t = NULL;
    int n = 0, cap = 0, start = 1;
    char line[1024];
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    while (fgets(line, sizeof line, f)) {
        double v[14];
        unsigned long seq, tus;
        int en, i;
        if (line[0] == '#') continue;
        if (line[0] == 'R') { start = 1; continue; }
        if (sscanf(line, "%lu %lu %lf %lf %lf %lf %lf %lf %lf %lf %d %lf %lf %lf", &seq, &tus,
                   &v[0], &v[1], &v[2], &v[3], &v[4], &v[5], &v[6], &v[7], &en, &v[8], &v[9],
                   &v[10]) != 14) continue;
        if (n == cap) {
            cap = cap ? 2 * cap : 4096;
            t = (tick_t *)realloc(t, (size_t)cap * sizeof *t);
        }
        memset(&t[n], 0, sizeof t[n]);
        t[n].in.seq = (uint32_t)seq; t[n].in.t_us = (uint32_t)tus;
        for (i = 0; i < BC_NQ; i++) {
            t[n].in.q[i] = (real_t)v[i];
            t[n].in.qd[i] = (real_t)v[3 + i];
        }
        t[n].in.h_ref = (real_t)v[6]; t[n].in.th_ref = (real_t)v[7]; t[n].in.enable = en;
        for (i = 0; i < BC_NQ; i++) t[n].tau_rec[i] = v[8 + i];
        t[n].run_start = start;
        start = 0;
        n++;
    }
    fclose(f);
    *n_out = n;
    return t;
}

/* Lines: "n m G(n*n) g(n) C(m*n) d(m)". */
static qpd_t *read_qps(const char *path, int *n_out) {
    FILE *f = fopen(path, "r");
    qpd_t *q = NULL;
    int n = 0, cap = 0;
    static char line[16384];
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    while (fgets(line, sizeof line, f)) {
        char *p = line, *e;
        int i, nn, mm;
        qpd_t x;
        if (line[0] == '#') continue;
        nn = (int)strtol(p, &e, 10); if (e == p) continue; p = e;
        mm = (int)strtol(p, &e, 10); p = e;
        if (nn != 3 || mm < 0 || mm > BC_QP_MMAX) continue;
        x.n = nn; x.m = mm;
        for (i = 0; i < 9; i++) { x.G[i] = strtod(p, &e); p = e; }
        for (i = 0; i < 3; i++) { x.g[i] = strtod(p, &e); p = e; }
        for (i = 0; i < 3 * mm; i++) { x.C[i] = strtod(p, &e); p = e; }
        for (i = 0; i < mm; i++) { x.d[i] = strtod(p, &e); p = e; }
        if (n == cap) {
            cap = cap ? 2 * cap : 1024;
            q = (qpd_t *)realloc(q, (size_t)cap * sizeof *q);
        }
        q[n++] = x;
    }
    fclose(f);
    *n_out = n;
    return q;
}

static void qp_load(const qpd_t *s, bc_qp_t *qp) {
    int i;
    qp->n = s->n; qp->m = s->m;
    for (i = 0; i < 9; i++) qp->G[i] = (real_t)s->G[i];
    for (i = 0; i < 3; i++) qp->g[i] = (real_t)s->g[i];
    for (i = 0; i < 3 * s->m; i++) qp->C[i] = (real_t)s->C[i];
    for (i = 0; i < s->m; i++) qp->d[i] = (real_t)s->d[i];
}

static void qp_store(const bc_qp_t *qp, qpd_t *s) {
    int i;
    s->n = qp->n; s->m = qp->m;
    for (i = 0; i < 9; i++) s->G[i] = (double)qp->G[i];
    for (i = 0; i < 3; i++) s->g[i] = (double)qp->g[i];
    for (i = 0; i < 3 * qp->m; i++) s->C[i] = (double)qp->C[i];
    for (i = 0; i < qp->m; i++) s->d[i] = (double)qp->d[i];
}

static int parse_list(const char *s, int *out, int max) {
    int n = 0;
    while (*s && n < max) {
        char *e;
        long a = strtol(s, &e, 10), b = a;
        if (e == s) break;
        s = e;
        if (*s == '-') { b = strtol(s + 1, &e, 10); s = e; }
        for (; a <= b && n < max; a++) out[n++] = (int)a;
        if (*s == ',') s++;
    }
    return n;
}

/* ---- sections ---- */
static bc_ctrl_cfg_t g_cfg;
static bc_ctrl_t g_ctrl;

static void bench_cold(FILE *o, const double *st, int ns, const int *plist, int np, int warmup,
                       int reps) {
    static bc_mpc_ws_t ws;
    bc_model_t model;
    int ip;
    bc_model_default(&model);
    fprintf(o, "\"mpc_cold\": {");
    for (ip = 0; ip < np; ip++) {
        bc_mpc_cfg_t cfg;
        bc_mpc_prob_t prob;
        bc_mpc_result_t r;
        bench_vec_t v = { 0, 0, 0 };
        real_t vp[BC_NV] = { BC_R(0.0), BC_R(0.0) };
        long codes[5] = { 0, 0, 0, 0, 0 }, it_sum = 0;
        int it_max = 0, rep, i;
        double gmax = 0.0, *mn = (double *)malloc((size_t)ns * sizeof(double));
        bench_vec_t vf = { 0, 0, 0 };
        for (i = 0; i < ns; i++) mn[i] = 1e300;
        bc_mpc_cfg_default(&cfg);
        cfg.horizon = plist[ip];
        if (bc_mpc_setup(&cfg, bc_model_total_mass(&model), model.g, BC_R(0.9), &prob) != BC_OK) {
            fprintf(stderr, "setup failed for P = %d\n", plist[ip]);
            exit(2);
        }
        for (rep = -warmup; rep < reps; rep++) {
            for (i = 0; i < ns; i++) {
                real_t s0[BC_NS];
                uint64_t t0, t1;
                s0[0] = (real_t)st[2 * i]; s0[1] = (real_t)st[2 * i + 1];
                ws.valid = 0;
                t0 = bench_now_ns();
                bc_mpc_solve(&cfg, &prob, &ws, s0, vp, 0, cfg.max_iter_cold, &r);
                t1 = bench_now_ns();
                if (rep < 0) continue;
                bench_push(&v, (double)(t1 - t0));
                if ((double)(t1 - t0) < mn[i]) mn[i] = (double)(t1 - t0);
                if (rep == 0) {
                    codes[r.code + 2]++;
                    it_sum += r.iters;
                    if (r.iters > it_max) it_max = r.iters;
                    if ((double)r.grad_norm > gmax) gmax = (double)r.grad_norm;
                }
            }
        }
        fprintf(o, "%s\"P%d\": {\"P\": %d, \"states\": %d, \"reps\": %d, \"time\": ",
                ip ? ", " : "", plist[ip], plist[ip], ns, reps);
        bench_stats_json(o, &v);
        for (i = 0; i < ns; i++) bench_push(&vf, mn[i]);
        fprintf(o, ", \"time_min_over_reps\": ");
        bench_stats_json(o, &vf);
        free(vf.x);
        free(mn);
        fprintf(o, ", \"codes\": {\"-2\": %ld, \"-1\": %ld, \"0\": %ld, \"1\": %ld, \"2\": %ld},"
                " \"mean_iters\": %.3f, \"max_iters\": %d, \"max_grad_norm\": %.3e,"
                " \"max_iter_cold\": %d, \"eps_grad\": %.3e}",
                codes[0], codes[1], codes[2], codes[3], codes[4],
                ns ? (double)it_sum / ns : 0.0, it_max, gmax, cfg.max_iter_cold,
                (double)cfg.eps_grad);
        free(v.x);
    }
    fprintf(o, "}");
}

static void bench_replay(FILE *o, const tick_t *tk, int nt, int reps, qpd_t **qdump,
                         int *nq_dump, int dump_every) {
    bench_vec_t mpc_warm = { 0, 0, 0 }, mpc_cold = { 0, 0, 0 }, idqp = { 0, 0, 0 };
    bench_vec_t tick = { 0, 0, 0 }, tick_mpc = { 0, 0, 0 };
    /* Per-tick minimum over the replays: every replay does the same work at a tick, so the
     * minimum is that tick's time without OS interference (preemption, interrupts). */
    bench_vec_t f_warm = { 0, 0, 0 }, f_id = { 0, 0, 0 }, f_tick = { 0, 0, 0 };
    double *m_mpc = (double *)malloc((size_t)nt * sizeof(double));
    double *m_id = (double *)malloc((size_t)nt * sizeof(double));
    double *m_tick = (double *)malloc((size_t)nt * sizeof(double));
    signed char *kind = (signed char *)calloc((size_t)nt, 1);
    long it_hist[32] = { 0 }, codes[5] = { 0, 0, 0, 0, 0 }, runs = 0, balance = 0;
    double tau_diff = 0.0;
    int pass, rep, k, i, nd = 0;
    *qdump = (qpd_t *)malloc((size_t)(nt / dump_every + 1) * sizeof(qpd_t));
    for (k = 0; k < nt; k++) m_mpc[k] = m_id[k] = m_tick[k] = 1e300;
    bc_ctrl_cfg_default(&g_cfg);
    for (pass = 0; pass < 2; pass++) {
        g_marks = pass == 0;
        for (rep = 0; rep < reps; rep++) {
            for (k = 0; k < nt; k++) {
                bc_output_t out;
                uint64_t t0, t1;
                if (tk[k].run_start) {
                    if (bc_ctrl_init(&g_ctrl, &g_cfg) != BC_OK) {
                        fprintf(stderr, "controller init failed\n");
                        exit(2);
                    }
                    if (pass == 0 && rep == 0) runs++;
                }
                for (i = 0; i < R_N; i++) g_hit[i] = 0;
                t0 = bench_now_ns();
                bc_ctrl_step(&g_ctrl, &tk[k].in, &out);
                t1 = bench_now_ns();
                if (pass == 1) {
                    if ((double)(t1 - t0) < m_tick[k]) m_tick[k] = (double)(t1 - t0);
                    bench_push(&tick, (double)(t1 - t0));
                    if (out.mpc_solved) bench_push(&tick_mpc, (double)(t1 - t0));
                    continue;
                }
                if (g_hit[R_MPC0] && g_hit[R_MPC1]) {
                    int cold = (g_ctrl.task.res.flags & BC_MPC_F_COLD) != 0u;
                    double dt = (double)(g_t[R_MPC1] - g_t[R_MPC0]);
                    bench_push(cold ? &mpc_cold : &mpc_warm, dt);
                    kind[k] = (signed char)(cold ? 2 : 1);
                    if (dt < m_mpc[k]) m_mpc[k] = dt;
                    if (rep == 0 && !cold) {
                        it_hist[g_ctrl.task.res.iters < 31 ? g_ctrl.task.res.iters : 31]++;
                        codes[g_ctrl.task.res.code + 2]++;
                    }
                }
                if (g_hit[R_ID0] && g_hit[R_ID1]) {
                    double dt = (double)(g_t[R_ID1] - g_t[R_ID0]);
                    bench_push(&idqp, dt);
                    if (dt < m_id[k]) m_id[k] = dt;
                    if (rep == 0 && k % dump_every == 0 && g_ctrl.isr.qp.m > 0)
                        qp_store(&g_ctrl.isr.qp, &(*qdump)[nd++]);
                }
                if (rep == 0) {
                    if (out.mode == BC_MODE_BALANCE) balance++;
                    for (i = 0; i < BC_NQ; i++) {
                        double d = (double)out.tau[i] - tk[k].tau_rec[i];
                        if (d < 0) d = -d;
                        if (d > tau_diff) tau_diff = d;
                    }
                }
            }
        }
    }
    g_marks = 0;
    *nq_dump = nd;
    for (k = 0; k < nt; k++) {
        if (kind[k] == 1) bench_push(&f_warm, m_mpc[k]);
        if (m_id[k] < 1e300) bench_push(&f_id, m_id[k]);
        bench_push(&f_tick, m_tick[k]);
    }
    fprintf(o, "\"replay\": {\"ticks\": %d, \"runs\": %ld, \"reps\": %d, \"balance_ticks\": %ld,"
            " \"horizon\": %d, \"mpc_iters_tick\": %d, \"max_tau_diff_vs_recorded\": %.3e,"
            " \"mpc_warm\": ", nt, runs, reps, balance, g_cfg.mpc.horizon, g_cfg.mpc_iters_tick,
            tau_diff);
    bench_stats_json(o, &mpc_warm);
    fprintf(o, ", \"mpc_cold\": ");
    bench_stats_json(o, &mpc_cold);
    fprintf(o, ", \"mpc_warm_codes\": {\"-2\": %ld, \"-1\": %ld, \"0\": %ld, \"1\": %ld,"
            " \"2\": %ld}",
            codes[0], codes[1], codes[2], codes[3], codes[4]);
    fprintf(o, ", \"mpc_warm_iters_hist\": [");
    for (i = 0; i <= g_cfg.mpc_iters_tick && i < 32; i++)
        fprintf(o, "%s%ld", i ? ", " : "", it_hist[i]);
    fprintf(o, "], \"idqp\": ");
    bench_stats_json(o, &idqp);
    fprintf(o, ", \"tick\": ");
    bench_stats_json(o, &tick);
    fprintf(o, ", \"tick_with_mpc\": ");
    bench_stats_json(o, &tick_mpc);
    fprintf(o, ", \"min_over_reps\": {\"mpc_warm\": ");
    bench_stats_json(o, &f_warm);
    fprintf(o, ", \"idqp\": ");
    bench_stats_json(o, &f_id);
    fprintf(o, ", \"tick\": ");
    bench_stats_json(o, &f_tick);
    fprintf(o, "}}");
    free(f_warm.x); free(f_id.x); free(f_tick.x);
    free(m_mpc); free(m_id); free(m_tick); free(kind);
    free(mpc_warm.x); free(mpc_cold.x); free(idqp.x); free(tick.x); free(tick_mpc.x);
}

static void bench_qps(FILE *o, const char *name, const qpd_t *q, int nq, int reps, int max_iter) {
    static bc_qp_t qp;
    bench_vec_t v = { 0, 0, 0 };
    const real_t tol = BC_REAL_IS_FLOAT ? BC_R(1e-5) : BC_R(1e-9);
    long ok = 0;
    int rep, i;
    for (rep = -1; rep < reps; rep++) {
        for (i = 0; i < nq; i++) {
            uint64_t t0, t1;
            int err;
            qp_load(&q[i], &qp);
            t0 = bench_now_ns();
            err = bc_qp_solve(&qp, max_iter, tol);
            t1 = bench_now_ns();
            if (rep < 0) continue;
            bench_push(&v, (double)(t1 - t0));
            if (rep == 0 && err == BC_OK) ok++;
        }
    }
    fprintf(o, "\"%s\": {\"problems\": %d, \"ok\": %ld, \"reps\": %d, \"time\": ",
            name, nq, ok, reps);
    bench_stats_json(o, &v);
    fprintf(o, "}");
    free(v.x);
}

int main(int argc, char **argv) {
    const char *states = NULL, *inputs = NULL, *qps_in = NULL, *qps_out = NULL, *out = NULL;
    int cpu = -1, warmup = 2, reps = 5, replay_reps = 3, qp_reps = 20, plist[64], np, i;
    double *st = NULL;
    int ns = 0;
    FILE *o;
    np = parse_list("1-20", plist, 64);
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
        if (!strcmp(a, "--cpu")) { cpu = atoi(v); i++; }
        else if (!strcmp(a, "--warmup")) { warmup = atoi(v); i++; }
        else if (!strcmp(a, "--reps")) { reps = atoi(v); i++; }
        else if (!strcmp(a, "--replay-reps")) { replay_reps = atoi(v); i++; }
        else if (!strcmp(a, "--qp-reps")) { qp_reps = atoi(v); i++; }
        else if (!strcmp(a, "--P")) { np = parse_list(v, plist, 64); i++; }
        else if (!strcmp(a, "--states")) { states = v; i++; }
        else if (!strcmp(a, "--inputs")) { inputs = v; i++; }
        else if (!strcmp(a, "--qps-in")) { qps_in = v; i++; }
        else if (!strcmp(a, "--qps-out")) { qps_out = v; i++; }
        else if (!strcmp(a, "--out")) { out = v; i++; }
        else { fprintf(stderr, "unknown option %s\n", a); return 2; }
    }
    if (!states || !out) { fprintf(stderr, "usage: see the header of bench_core.c\n"); return 2; }
    cpu = bench_pin(cpu);
    st = read_states(states, &ns);
    o = fopen(out, "w");
    if (!o) { fprintf(stderr, "cannot write %s\n", out); return 2; }
    fprintf(o, "{\"precision\": \"%s\", \"p_max\": %d, \"cpu\": %d, \"clock_overhead_ns\": %.1f,\n",
            BC_REAL_IS_FLOAT ? "float" : "double", BC_P_MAX, cpu, bench_clock_overhead_ns());
    bench_cold(o, st, ns, plist, np, warmup, reps);
    if (inputs) {
        int nt = 0, nq = 0;
        qpd_t *qd = NULL;
        tick_t *tk = read_inputs(inputs, &nt);
        fprintf(o, ",\n");
        bench_replay(o, tk, nt, replay_reps, &qd, &nq, 4);
        fprintf(o, ",\n\"qp\": {");
        bench_qps(o, "recorded", qd, nq, qp_reps, g_cfg.idqp.max_iter);
        if (qps_out) {
            FILE *f = fopen(qps_out, "w");
            int k, j;
            if (!f) { fprintf(stderr, "cannot write %s\n", qps_out); return 2; }
            for (k = 0; k < nq; k++) {
                fprintf(f, "%d %d", qd[k].n, qd[k].m);
                for (j = 0; j < 9; j++) fprintf(f, " %.17g", qd[k].G[j]);
                for (j = 0; j < 3; j++) fprintf(f, " %.17g", qd[k].g[j]);
                for (j = 0; j < 3 * qd[k].m; j++) fprintf(f, " %.17g", qd[k].C[j]);
                for (j = 0; j < qd[k].m; j++) fprintf(f, " %.17g", qd[k].d[j]);
                fprintf(f, "\n");
            }
            fclose(f);
        }
        if (qps_in) {
            int nqi = 0;
            qpd_t *qi = read_qps(qps_in, &nqi);
            fprintf(o, ", ");
            bench_qps(o, "perturbed", qi, nqi, qp_reps, g_cfg.idqp.max_iter);
            free(qi);
        }
        fprintf(o, "}");
        free(tk); free(qd);
    }
    fprintf(o, "}\n");
    fclose(o);
    free(st);
    return 0;
}
