/* Records the MPC problems and ID-QPs of a replayed closed loop (issue 14): feeds the
 * bench's input stream (tools/bench/run_bench.py, inputs.txt) to bc_ctrl_step (double,
 * with the region markers) and writes, at every MPC solve, the problem the core solved:
 *
 *   record --inputs FILE --ticks OUT --qps OUT [--qp-every N]
 *
 * ticks: "R" per run, then "x_c L vp_Lc vp_ua vmax_Lc z" per solve (z, the height the
 * core's prediction was built for, is informative: the peers solve at z = 0.9 m);
 * qps: every N-th ID-QP as "n m G(9) g(3) C(3m) d(m)" (min 1/2 x'Gx + g'x, Cx >= d). */
#include "bench_util.h"
#include "bc_ctrl.h"

static bc_ctrl_cfg_t g_cfg;
static bc_ctrl_t g_ctrl;
static FILE *g_ticks, *g_qps;
static int g_qp_every = 4;
static long g_idqp_n;
static double g_s[2], g_vp[2];

void bc_mark_tick_begin(void) {}
void bc_mark_tick_end(void) {}
void bc_mark_est_begin(void) {}
void bc_mark_est_end(void) {}
void bc_mark_idqp_begin(void) {}

void bc_mark_mpc_begin(void) {
    const bc_task_state_t *t = &g_ctrl.task;
    g_s[0] = (double)g_ctrl.xfer.snap.s[0]; g_s[1] = (double)g_ctrl.xfer.snap.s[1];
    g_vp[0] = (double)t->vhist[t->vhist_pos][0]; g_vp[1] = (double)t->vhist[t->vhist_pos][1];
}

void bc_mark_mpc_end(void) {
    fprintf(g_ticks, "%.17g %.17g %.17g %.17g %.17g %.17g\n", g_s[0], g_s[1], g_vp[0], g_vp[1],
            (double)g_ctrl.task.prob.vmax[0], (double)g_ctrl.task.prob_h);
}

void bc_mark_idqp_end(void) {
    const bc_qp_t *q = &g_ctrl.isr.qp;
    int i;
    if (g_idqp_n++ % g_qp_every != 0 || q->n != 3) return;
    fprintf(g_qps, "%d %d", q->n, q->m);
    for (i = 0; i < 9; i++) fprintf(g_qps, " %.17g", (double)q->G[i]);
    for (i = 0; i < 3; i++) fprintf(g_qps, " %.17g", (double)q->g[i]);
    for (i = 0; i < 3 * q->m; i++) fprintf(g_qps, " %.17g", (double)q->C[i]);
    for (i = 0; i < q->m; i++) fprintf(g_qps, " %.17g", (double)q->d[i]);
    fprintf(g_qps, "\n");
}

int main(int argc, char **argv) {
    const char *inputs = NULL, *ticks = NULL, *qps = NULL;
    char line[1024];
    FILE *f;
    int i;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
        if (!strcmp(a, "--inputs")) { inputs = v; i++; }
        else if (!strcmp(a, "--ticks")) { ticks = v; i++; }
        else if (!strcmp(a, "--qps")) { qps = v; i++; }
        else if (!strcmp(a, "--qp-every")) { g_qp_every = atoi(v); i++; }
        else { fprintf(stderr, "unknown option %s\n", a); return 2; }
    }
    if (!inputs || !ticks || !qps || g_qp_every < 1) {
        fprintf(stderr, "usage: record --inputs FILE --ticks OUT --qps OUT [--qp-every N]\n");
        return 2;
    }
    f = fopen(inputs, "r");
    g_ticks = fopen(ticks, "w");
    g_qps = fopen(qps, "w");
    if (!f || !g_ticks || !g_qps) { fprintf(stderr, "cannot open the files\n"); return 2; }
    bc_ctrl_cfg_default(&g_cfg);
    while (fgets(line, sizeof line, f)) {
        double v[8];
        unsigned long seq, tus;
        int en;
        bc_input_t in;
        bc_output_t out;
        if (line[0] == '#') continue;
        if (line[0] == 'R') {
            if (bc_ctrl_init(&g_ctrl, &g_cfg) != BC_OK) { fprintf(stderr, "init\n"); return 2; }
            fprintf(g_ticks, "R\n");
            continue;
        }
        if (sscanf(line, "%lu %lu %lf %lf %lf %lf %lf %lf %lf %lf %d", &seq, &tus, &v[0], &v[1],
                   &v[2], &v[3], &v[4], &v[5], &v[6], &v[7], &en) != 11) continue;
        in.seq = (uint32_t)seq; in.t_us = (uint32_t)tus;
        for (i = 0; i < 3; i++) { in.q[i] = (real_t)v[i]; in.qd[i] = (real_t)v[3 + i]; }
        in.h_ref = (real_t)v[6]; in.th_ref = (real_t)v[7]; in.enable = en;
        bc_ctrl_step(&g_ctrl, &in, &out);
    }
    fclose(f); fclose(g_ticks); fclose(g_qps);
    return 0;
}
