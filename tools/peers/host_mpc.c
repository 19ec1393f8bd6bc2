/* Host driver of an MPC peer backend (peer.h).
 *
 *   host_mpc --ticks FILE --reps N --out FILE       replay: every tick of FILE in order
 *   host_mpc --mc STATES --windows W --out FILE     section 5.1 closed loop, ideal ALIP
 *
 * Ticks file: "R" starts a run (the warm start is forgotten), else "x_c L vp_Lc vp_ua
 * vmax_Lc". Replay output, one line per tick: "status iters t_1 .. t_N V(2P)", times in
 * ns of each of the N replays (the first replay is also timed; the caller filters).
 * Monte Carlo: from each state, W windows of 0.05 s on s+ = A_d s + B_d v_0 (double),
 * v_prev the previous window's v_0. Output per run: "fails max|y|/zeta x_c_end
 * y_end/zeta mean_iters". */
#include "bench_util.h"
#include "peer.h"
#include "peer_heap.h"
#include "peer_mpc_const.h"

#define MAX_TICKS 200000

static peer_tick_t g_t[MAX_TICKS];
static unsigned char g_run[MAX_TICKS];  /* 1: a run starts at this tick */

static int read_ticks(const char *path) {
    FILE *f = fopen(path, "r");
    char line[512];
    int n = 0, start = 1;
    if (!f) { fprintf(stderr, "cannot open %s\n", path); exit(2); }
    while (fgets(line, sizeof line, f) && n < MAX_TICKS) {
        double a[5];
        if (line[0] == 'R') { start = 1; continue; }
        if (line[0] == '#' || sscanf(line, "%lf %lf %lf %lf %lf", &a[0], &a[1], &a[2], &a[3],
                                     &a[4]) != 5) continue;
        g_t[n].s0[0] = (preal)a[0]; g_t[n].s0[1] = (preal)a[1];
        g_t[n].vp[0] = (preal)a[2]; g_t[n].vp[1] = (preal)a[3];
        g_t[n].vmax_lc = (preal)a[4];
        g_run[n] = (unsigned char)start;
        start = 0;
        n++;
    }
    fclose(f);
    return n;
}

int main(int argc, char **argv) {
    const char *ticks = NULL, *mc = NULL, *out = NULL;
    int reps = 3, windows = 100, cpu = -1, i, k, r;
    FILE *o;
    static preal V[PEER_NV];
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : "";
        if (!strcmp(a, "--ticks")) { ticks = v; i++; }
        else if (!strcmp(a, "--mc")) { mc = v; i++; }
        else if (!strcmp(a, "--out")) { out = v; i++; }
        else if (!strcmp(a, "--reps")) { reps = atoi(v); i++; }
        else if (!strcmp(a, "--windows")) { windows = atoi(v); i++; }
        else if (!strcmp(a, "--cpu")) { cpu = atoi(v); i++; }
        else { fprintf(stderr, "unknown option %s\n", a); return 2; }
    }
    if (!out || (!ticks && !mc) || reps < 1 || reps > 64) {
        fprintf(stderr, "usage: host_mpc (--ticks FILE [--reps N] | --mc FILE [--windows W])"
                        " --out FILE\n");
        return 2;
    }
    bench_pin(cpu);
    o = fopen(out, "w");
    if (!o) { fprintf(stderr, "cannot write %s\n", out); return 2; }
    if (ticks) {
        int n = read_ticks(ticks);
        static uint64_t tt[64];
        static int st0[MAX_TICKS], it0[MAX_TICKS];
        static float t_ns[64][MAX_TICKS];
        static preal V0[MAX_TICKS][PEER_NV];
        peer_heap_mark(0);
        if (peer_mpc_init(PEER_MODE_TICK) != 0) { fprintf(stderr, "init failed\n"); return 2; }
        peer_heap_mark(1);
        for (r = 0; r < reps; r++) {
            for (k = 0; k < n; k++) {
                int it = 0, st;
                if (g_run[k]) peer_mpc_reset();
                tt[0] = bench_now_ns();
                st = peer_mpc_solve(&g_t[k], V, &it);
                tt[1] = bench_now_ns();
                t_ns[r][k] = (float)(tt[1] - tt[0]);
                if (r == 0) {
                    st0[k] = st; it0[k] = it;
                    memcpy(V0[k], V, sizeof V);
                }
            }
        }
        peer_heap_mark(2);
        peer_heap_line(o);
        for (k = 0; k < n; k++) {
            fprintf(o, "%d %d", st0[k], it0[k]);
            for (r = 0; r < reps; r++) fprintf(o, " %.0f", (double)t_ns[r][k]);
            for (i = 0; i < PEER_NV; i++) fprintf(o, " %.9g", (double)V0[k][i]);
            fprintf(o, "\n");
        }
    } else {
        static const double AD[4] = PEER_K(AD), BD[4] = PEER_K(BD), CP[2] = PEER_K(CP);
        const double zeta = PEER_K(ZETA);
        FILE *f = fopen(mc, "r");
        double x, L;
        if (!f) { fprintf(stderr, "cannot open %s\n", mc); return 2; }
        if (peer_mpc_init(PEER_MODE_WINDOW) != 0) { fprintf(stderr, "init failed\n"); return 2; }
        while (fscanf(f, "%lf %lf", &x, &L) == 2) {
            double s[2] = { x, L }, vp[2] = { 0, 0 }, ymax = 0, y;
            long iters = 0;
            int fails = 0, w;
            peer_mpc_reset();
            for (w = 0; w < windows; w++) {
                peer_tick_t t;
                int it = 0, st;
                double v0, v1, sn0, sn1;
                t.s0[0] = (preal)s[0]; t.s0[1] = (preal)s[1];
                t.vp[0] = (preal)vp[0]; t.vp[1] = (preal)vp[1];
                t.vmax_lc = (preal)PEER_K(VMAX_LC);
                st = peer_mpc_solve(&t, V, &it);
                iters += it;
                v0 = (double)V[0]; v1 = (double)V[1];
                if (st != 0 || !(v0 == v0) || !(v1 == v1)) fails++;
                if (!(v0 == v0)) v0 = 0;  /* NaN: hold zero */
                if (!(v1 == v1)) v1 = 0;
                sn0 = AD[0] * s[0] + AD[1] * s[1] + BD[0] * v0 + BD[1] * v1;
                sn1 = AD[2] * s[0] + AD[3] * s[1] + BD[2] * v0 + BD[3] * v1;
                s[0] = sn0; s[1] = sn1;
                vp[0] = v0; vp[1] = v1;
                y = CP[0] * s[0] + CP[1] * s[1];
                if (y < 0) y = -y;
                if (y > ymax) ymax = y;
            }
            y = CP[0] * s[0] + CP[1] * s[1];
            fprintf(o, "%d %.6g %.6g %.6g %.4f\n", fails, ymax / zeta, s[0], y / zeta,
                    (double)iters / windows);
        }
        fclose(f);
    }
    fclose(o);
    return 0;
}
