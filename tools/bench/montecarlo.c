/* The seed's section 5.1 Monte Carlo on the ideal ALIP model (SPEC section 10):
 * for each horizon P and each solver (Newton, gradient descent), closed-loop runs from
 * random initial states on the MPC's own discrete model s+ = A_d s + B_d v_0, applying
 * v_0 for each 0.05 s window and re-solving, as the seed did. Every MPC call is counted.
 *
 *   montecarlo [--cpu N] [--states N] [--windows N] [--P LIST] [--seed N] [--frac F]
 *              [--max-iter N] [--max-iter-cold N] [--seed-form] [--euler] --out FILE.json
 *
 * Initial states: x_c ~ U(-d_max, d_max), L ~ U(-zeta, zeta), rejected unless
 * |c^T s0| < frac zeta (capturable; frac = 0.8 as for the cold-solve benchmark). The same
 * states (splitmix64, --seed) are used for every P and both solvers. The first call of a
 * run is a cold solve (feedback-rollout guess, cap max_iter_cold); later calls are warm
 * started from the previous plan shifted by one window (cap max_iter), v_prev being the
 * input applied in the previous window. */
#include "bench_util.h"
#include "bc_mpc.h"
#include "bc_model.h"

typedef struct {
    long calls, codes[5], iters, runs_diverged, relaxed;
    double t_ns, t_iter_ns; /* total time, time of calls that iterated */
    long iter_calls;        /* calls with at least one iteration */
    double max_ns;
    double final_cp_max;    /* largest |capture point| (m) at the end of a run */
    double med_ns, med_iter_ns; /* medians of the call time and of time / iterations */
} agg_t;

/* Per-call samples of one (solver, P): durations and durations per iteration (ns). */
static bench_vec_t g_t, g_ti;
/* All calls of one solver over every P (for the totals' medians). */
static bench_vec_t g_all, g_all_i;

static void run_one(bc_solver_t solver, int P, const double *st, int ns, int windows,
                    int max_iter, int max_iter_cold, int seed_form, int euler, agg_t *a) {
    static bc_mpc_ws_t ws;
    bc_mpc_cfg_t cfg;
    bc_mpc_prob_t prob;
    bc_model_t model;
    int i, w;
    bc_model_default(&model);
    bc_mpc_cfg_default(&cfg);
    cfg.horizon = P;
    cfg.solver = solver;
    if (seed_form) cfg.cp_form = BC_CP_SEED;
    if (euler) cfg.disc = BC_DISC_EULER;
    if (max_iter > 0) cfg.max_iter = max_iter;
    if (max_iter_cold > 0) cfg.max_iter_cold = max_iter_cold;
    if (bc_mpc_setup(&cfg, bc_model_total_mass(&model), model.g, BC_R(0.9), &prob) != BC_OK) {
        fprintf(stderr, "setup failed for P = %d\n", P);
        exit(2);
    }
    memset(a, 0, sizeof *a);
    g_t.n = g_ti.n = 0;
    for (i = 0; i < ns; i++) {
        real_t s[BC_NS], vp[BC_NV] = { BC_R(0.0), BC_R(0.0) };
        int diverged = 0;
        double cp;
        s[0] = (real_t)st[2 * i]; s[1] = (real_t)st[2 * i + 1];
        ws.valid = 0;
        for (w = 0; w < windows; w++) {
            bc_mpc_result_t r;
            real_t sn[BC_NS];
            uint64_t t0, t1;
            int warm = ws.valid;
            if (warm) bc_mpc_shift(&prob, &ws, BC_R(1.0));
            t0 = bench_now_ns();
            bc_mpc_solve(&cfg, &prob, &ws, s, vp, warm, warm ? cfg.max_iter : cfg.max_iter_cold,
                         &r);
            t1 = bench_now_ns();
            a->calls++;
            a->codes[r.code + 2]++;
            a->iters += r.iters;
            a->t_ns += (double)(t1 - t0);
            if ((double)(t1 - t0) > a->max_ns) a->max_ns = (double)(t1 - t0);
            bench_push(&g_t, (double)(t1 - t0));
            if (r.iters > 0) {
                a->t_iter_ns += (double)(t1 - t0);
                a->iter_calls++;
                bench_push(&g_ti, (double)(t1 - t0) / (double)r.iters);
            }
            if (r.flags & BC_MPC_F_RELAXED) a->relaxed++;
            if (r.code == BC_MPC_DIVERGED) diverged = 1;
            bc_alip_predict(&prob.alip, s, r.v0, sn);
            s[0] = sn[0]; s[1] = sn[1];
            vp[0] = r.v0[0]; vp[1] = r.v0[1];
        }
        a->runs_diverged += diverged;
        cp = (double)s[0] + (double)s[1] / (double)(prob.alip.m * prob.alip.z * prob.alip.omega);
        if (cp < 0) cp = -cp;
        if (cp > a->final_cp_max) a->final_cp_max = cp;
    }
    for (i = 0; i < (int)g_t.n; i++) bench_push(&g_all, g_t.x[i]);
    for (i = 0; i < (int)g_ti.n; i++) bench_push(&g_all_i, g_ti.x[i]);
    qsort(g_t.x, g_t.n, sizeof *g_t.x, bench_cmp);
    qsort(g_ti.x, g_ti.n, sizeof *g_ti.x, bench_cmp);
    a->med_ns = bench_q(g_t.x, g_t.n, 0.5);
    a->med_iter_ns = bench_q(g_ti.x, g_ti.n, 0.5);
}

static void agg_json(FILE *o, const agg_t *a) {
    int c;
    double n = a->calls ? (double)a->calls : 1.0;
    fprintf(o, "{\"calls\": %ld, \"codes\": {", a->calls);
    for (c = 0; c < 5; c++) fprintf(o, "%s\"%d\": %ld", c ? ", " : "", c - 2, a->codes[c]);
    fprintf(o, "}, \"mean_iters\": %.4f, \"mean_solve_us\": %.4f, \"max_solve_us\": %.4f,"
            " \"per_iter_us\": %.4f, \"runs_diverged\": %ld, \"relaxed\": %ld,"
            " \"final_cp_max_m\": %.3e, \"median_solve_us\": %.4f, \"median_per_iter_us\": %.4f}",
            (double)a->iters / n, a->t_ns / n * 1e-3, a->max_ns * 1e-3,
            a->iters ? a->t_iter_ns / (double)a->iters * 1e-3 : 0.0, a->runs_diverged,
            a->relaxed, a->final_cp_max, a->med_ns * 1e-3, a->med_iter_ns * 1e-3);
}

int main(int argc, char **argv) {
    const char *out = NULL;
    int cpu = -1, ns = 50, windows = 100, plist[64], np, i, k, max_iter = 0, max_iter_cold = 0;
    int seed_form = 0, euler = 0, si;
    uint64_t seed = 1;
    double frac = 0.8, *st;
    FILE *o;
    bc_mpc_cfg_t cfg;
    bc_mpc_prob_t prob;
    bc_model_t model;
    const char *names[2] = { "newton", "ngd" };
    np = 0;
    for (k = 1; k <= 20 && k <= BC_P_MAX; k++) plist[np++] = k;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
        if (!strcmp(a, "--cpu")) { cpu = atoi(v); i++; }
        else if (!strcmp(a, "--states")) { ns = atoi(v); i++; }
        else if (!strcmp(a, "--windows")) { windows = atoi(v); i++; }
        else if (!strcmp(a, "--seed")) { seed = (uint64_t)strtoull(v, NULL, 10); i++; }
        else if (!strcmp(a, "--frac")) { frac = atof(v); i++; }
        else if (!strcmp(a, "--max-iter")) { max_iter = atoi(v); i++; }
        else if (!strcmp(a, "--max-iter-cold")) { max_iter_cold = atoi(v); i++; }
        else if (!strcmp(a, "--seed-form")) seed_form = 1;
        else if (!strcmp(a, "--euler")) euler = 1;
        else if (!strcmp(a, "--P")) {
            const char *s = v;
            np = 0;
            while (*s && np < 64) {
                char *e;
                long lo = strtol(s, &e, 10), hi = lo;
                if (e == s) break;
                s = e;
                if (*s == '-') { hi = strtol(s + 1, &e, 10); s = e; }
                for (; lo <= hi && np < 64; lo++) plist[np++] = (int)lo;
                if (*s == ',') s++;
            }
            i++;
        }
        else if (!strcmp(a, "--out")) { out = v; i++; }
        else { fprintf(stderr, "unknown option %s\n", a); return 2; }
    }
    if (!out || ns < 1 || windows < 1) { fprintf(stderr, "usage: see montecarlo.c\n"); return 2; }
    cpu = bench_pin(cpu);
    /* States, against the default problem's capture direction and bound. */
    bc_model_default(&model);
    bc_mpc_cfg_default(&cfg);
    if (seed_form) cfg.cp_form = BC_CP_SEED;
    (void)bc_mpc_setup(&cfg, bc_model_total_mass(&model), model.g, BC_R(0.9), &prob);
    st = (double *)malloc(2 * (size_t)ns * sizeof *st);
    for (i = 0; i < ns;) {
        double x = bench_rng_uniform(&seed, -(double)cfg.d_max, (double)cfg.d_max);
        double l = bench_rng_uniform(&seed, -(double)prob.zeta, (double)prob.zeta);
        double y = (double)prob.c[0] * x + (double)prob.c[1] * l;
        if (y < 0) y = -y;
        if (y < frac * (double)prob.zeta) { st[2 * i] = x; st[2 * i + 1] = l; i++; }
    }
    o = fopen(out, "w");
    if (!o) { fprintf(stderr, "cannot write %s\n", out); return 2; }
    fprintf(o, "{\"precision\": \"%s\", \"cpu\": %d, \"states\": %d, \"windows\": %d,"
            " \"frac\": %.3f, \"cp_form\": \"%s\", \"disc\": \"%s\", \"max_iter\": %d,"
            " \"max_iter_cold\": %d,\n",
            BC_REAL_IS_FLOAT ? "float" : "double", cpu, ns, windows, frac,
            seed_form ? "seed" : "dcm", euler ? "euler" : "zoh",
            max_iter > 0 ? max_iter : cfg.max_iter,
            max_iter_cold > 0 ? max_iter_cold : cfg.max_iter_cold);
    for (si = 0; si < 2; si++) {
        agg_t tot;
        memset(&tot, 0, sizeof tot);
        g_all.n = g_all_i.n = 0;
        fprintf(o, "%s\"%s\": {\"per_P\": {", si ? ",\n" : "", names[si]);
        for (k = 0; k < np; k++) {
            agg_t a;
            int c;
            run_one(si ? BC_SOLVER_NGD : BC_SOLVER_NEWTON, plist[k], st, ns, windows, max_iter,
                    max_iter_cold, seed_form, euler, &a);
            fprintf(o, "%s\"%d\": ", k ? ", " : "", plist[k]);
            agg_json(o, &a);
            tot.calls += a.calls; tot.iters += a.iters; tot.t_ns += a.t_ns;
            tot.t_iter_ns += a.t_iter_ns; tot.iter_calls += a.iter_calls;
            tot.runs_diverged += a.runs_diverged; tot.relaxed += a.relaxed;
            for (c = 0; c < 5; c++) tot.codes[c] += a.codes[c];
            if (a.max_ns > tot.max_ns) tot.max_ns = a.max_ns;
            if (a.final_cp_max > tot.final_cp_max) tot.final_cp_max = a.final_cp_max;
        }
        qsort(g_all.x, g_all.n, sizeof *g_all.x, bench_cmp);
        qsort(g_all_i.x, g_all_i.n, sizeof *g_all_i.x, bench_cmp);
        tot.med_ns = bench_q(g_all.x, g_all.n, 0.5);
        tot.med_iter_ns = bench_q(g_all_i.x, g_all_i.n, 0.5);
        fprintf(o, "}, \"total\": ");
        agg_json(o, &tot);
        fprintf(o, "}");
    }
    fprintf(o, "}\n");
    fclose(o);
    free(st);
    return 0;
}
