/* Host driver of an ID-QP peer backend (peer.h):
 *
 *   host_idqp --qps FILE [--reps N] --out FILE
 *
 * QPs: "n m G(9) g(3) C(3m) d(m)" per line (tools/bench format). Output, one line per QP
 * in order: "status iters t_1 .. t_N x(3)", times in ns of each of the N passes. */
#include "bench_util.h"
#include "peer.h"
#include "peer_heap.h"

#define MAX_QPS 50000
static peer_qp_t g_q[MAX_QPS];

static int read_qps(const char *path) {
    FILE *f = fopen(path, "r");
    static char line[16384];
    int n = 0;
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    while (fgets(line, sizeof line, f) && n < MAX_QPS) {
        char *p = line, *e;
        int i, nn, mm;
        peer_qp_t *q = &g_q[n];
        if (line[0] == '#') continue;
        nn = (int)strtol(p, &e, 10); if (e == p) continue; p = e;
        mm = (int)strtol(p, &e, 10); p = e;
        if (nn != 3 || mm < 0 || mm > PEER_QP_MMAX) continue;
        memset(q, 0, sizeof *q);
        q->n = nn; q->m = mm;
        for (i = 0; i < 9; i++) { q->G[i] = (preal)strtod(p, &e); p = e; }
        for (i = 0; i < 3; i++) { q->g[i] = (preal)strtod(p, &e); p = e; }
        for (i = 0; i < 3 * mm; i++) { q->C[i] = (preal)strtod(p, &e); p = e; }
        for (i = 0; i < mm; i++) { q->d[i] = (preal)strtod(p, &e); p = e; }
        n++;
    }
    fclose(f);
    return n;
}

int main(int argc, char **argv) {
    const char *qps = NULL, *out = NULL;
    int reps = 3, cpu = -1, i, k, r, n;
    static float t_ns[64][MAX_QPS];
    static int st0[MAX_QPS], it0[MAX_QPS];
    static preal x0[MAX_QPS][3];
    FILE *o;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
        if (!strcmp(a, "--qps")) { qps = v; i++; }
        else if (!strcmp(a, "--out")) { out = v; i++; }
        else if (!strcmp(a, "--reps")) { reps = atoi(v); i++; }
        else if (!strcmp(a, "--cpu")) { cpu = atoi(v); i++; }
        else { fprintf(stderr, "unknown option %s\n", a); return 2; }
    }
    if (!qps || !out || reps < 1 || reps > 64) {
        fprintf(stderr, "usage: host_idqp --qps FILE [--reps N] --out FILE\n");
        return 2;
    }
    bench_pin(cpu);
    n = read_qps(qps);
    peer_heap_mark(0);
    if (peer_qp_init() != 0) { fprintf(stderr, "init failed\n"); return 2; }
    peer_heap_mark(1);
    for (r = 0; r < reps; r++) {
        for (k = 0; k < n; k++) {
            preal x[3];
            int it = 0, st;
            uint64_t t0 = bench_now_ns(), t1;
            st = peer_qp_solve(&g_q[k], x, &it);
            t1 = bench_now_ns();
            t_ns[r][k] = (float)(t1 - t0);
            if (r == 0) {
                st0[k] = st; it0[k] = it;
                x0[k][0] = x[0]; x0[k][1] = x[1]; x0[k][2] = x[2];
            }
        }
    }
    peer_heap_mark(2);
    o = fopen(out, "w");
    if (!o) { fprintf(stderr, "cannot write %s\n", out); return 2; }
    peer_heap_line(o);
    for (k = 0; k < n; k++) {
        fprintf(o, "%d %d", st0[k], it0[k]);
        for (r = 0; r < reps; r++) fprintf(o, " %.0f", (double)t_ns[r][k]);
        fprintf(o, " %.9g %.9g %.9g\n", (double)x0[k][0], (double)x0[k][1], (double)x0[k][2]);
    }
    fclose(o);
    return 0;
}
