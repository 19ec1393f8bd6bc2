/* bc_fw: the firmware host executable (see bc_fw.h).
 *
 *   bc_fw --transport lcm [--lcm-url URL] [--channel-prefix TPM_]
 *   bc_fw --transport can [--can-if vcan0]
 *         [--mode lockstep|realtime] [--solver newton|ngd] [--horizon P]
 *         [--mpc-period N] [--status-div N] [--run-s S] [--idle-exit-s S]
 *
 * Runs until SIGINT/SIGTERM (or --run-s / --idle-exit-s), then prints one JSON summary
 * line on stdout: counters by reason, tick-time percentiles, final mode and faults. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "bc_fw.h"
#include "bc_hal.h"

int bc_fw_seq_check(const bc_fw_seq_t *s, int64_t seq, int64_t utime) {
    if (!s->have) return 0;
    if (seq == s->last) return 1;
    if (seq < s->last || utime <= s->last_utime) return 2;
    /* differences only after the ordering checks: no signed overflow */
    if ((uint64_t)seq - (uint64_t)s->last > (uint64_t)BC_FW_SEQ_WINDOW
        || (uint64_t)utime - (uint64_t)s->last_utime > (uint64_t)BC_FW_UTIME_WINDOW_US)
        return 3;
    return 0;
}

void bc_fw_seq_accept(bc_fw_seq_t *s, int64_t seq, int64_t utime) {
    s->have = 1;
    s->last = seq;
    s->last_utime = utime;
}

static int finite_d(double x) { double d = x - x; return d == d; }

int bc_fw_state_ok(const bc_fw_t *fw, const double q[3], const double qd[3]) {
    int i;
    for (i = 0; i < 3; i++) {
        if (!finite_d(q[i]) || !finite_d(qd[i])) return 0;
        if (q[i] > (double)fw->cfg.q_abs_max || q[i] < -(double)fw->cfg.q_abs_max) return 0;
        if (qd[i] > (double)fw->cfg.qd_abs_max || qd[i] < -(double)fw->cfg.qd_abs_max) return 0;
    }
    return 1;
}

int bc_fw_set_ref(bc_fw_t *fw, double h_ref, double th_ref, int mode_request) {
    const bc_ctrl_cfg_t *c = &fw->cfg;
    const double pi_2 = 1.5707963267948966;
    if (!finite_d(h_ref) || !finite_d(th_ref) || mode_request < 0
        || mode_request > BC_MSG_REQ_MAX || h_ref < (double)c->h_ref_min
        || h_ref > (double)c->h_ref_max || th_ref - pi_2 > (double)c->th_ref_tol
        || pi_2 - th_ref > (double)c->th_ref_tol) {
        fw->n.out_of_range++;
        return -1;
    }
    fw->h_ref = (real_t)h_ref;
    fw->th_ref = (real_t)th_ref;
    if (mode_request == BC_MSG_REQ_RESET) bc_ctrl_reset(&fw->ctrl);  /* enable unchanged */
    else fw->enable = mode_request == BC_MSG_REQ_BALANCE;
    fw->n.rx_ref++;
    return 0;
}

static void note_tick(bc_fw_t *fw, uint64_t t0) {
    uint64_t d = bc_hal_now_us() - t0;
    fw->tick_us = (double)d;
    if (fw->tick_us > fw->tick_us_max) fw->tick_us_max = fw->tick_us;
    fw->hist[d > BC_FW_HIST_N ? BC_FW_HIST_N : d]++;
}

void bc_fw_step(bc_fw_t *fw, uint32_t seq, uint32_t t_us, const double q[3],
                const double qd[3]) {
    bc_input_t in;
    uint64_t t0;
    int i;
    in.seq = seq;
    in.t_us = t_us;
    for (i = 0; i < BC_NQ; i++) { in.q[i] = (real_t)q[i]; in.qd[i] = (real_t)qd[i]; }
    in.h_ref = fw->h_ref;
    in.th_ref = fw->th_ref;
    in.enable = fw->enable;
    memset(&fw->out, 0, sizeof fw->out);
    t0 = bc_hal_now_us();
    bc_ctrl_step(&fw->ctrl, &in, &fw->out);
    note_tick(fw, t0);
    fw->n.steps++;
    fw->last_step_t_us = t_us;
    fw->idle_ticks = 0u;
}

void bc_fw_no_input(bc_fw_t *fw) {
    uint64_t t0 = bc_hal_now_us();
    bc_output_t prev = fw->out;
    fw->idle_ticks++;
    bc_ctrl_no_input(&fw->ctrl, fw->last_step_t_us + fw->idle_ticks * fw->cfg.tick_us,
                     &fw->out);
    /* no_input leaves the MPC fields alone: keep the last tick's diagnostics */
    fw->out.mpc_code = prev.mpc_code;
    fw->out.mpc_iters = prev.mpc_iters;
    fw->out.mpc_grad_norm = prev.mpc_grad_norm;
    note_tick(fw, t0);
    fw->n.no_input++;
}

void bc_fw_note_wake(bc_fw_t *fw, uint64_t deadline_us, uint64_t now_us) {
    uint64_t d = now_us > deadline_us ? now_us - deadline_us : 0u;
    if ((double)d > fw->late_us_max) fw->late_us_max = (double)d;
    fw->late_hist[d > BC_FW_HIST_N ? BC_FW_HIST_N : d]++;
}

int bc_fw_should_stop(const bc_fw_t *fw) {
    uint64_t now;
    if (bc_hal_stop_requested()) return 1;
    now = bc_hal_now_us();
    if (fw->opt.run_s > 0.0 && (double)(now - fw->t_start_us) > fw->opt.run_s * 1e6) return 1;
    if (fw->opt.idle_exit_s > 0.0 && (double)(now - fw->t_last_rx_us) > fw->opt.idle_exit_s * 1e6)
        return 1;
    return 0;
}

static double hist_pct(const uint32_t *hist, double p) {
    uint64_t total = 0, acc = 0, want;
    int i;
    for (i = 0; i <= BC_FW_HIST_N; i++) total += hist[i];
    if (total == 0) return 0.0;
    want = (uint64_t)(p / 100.0 * (double)total + 0.5);
    if (want < 1) want = 1;
    for (i = 0; i <= BC_FW_HIST_N; i++) {
        acc += hist[i];
        if (acc >= want) return (double)i;
    }
    return (double)BC_FW_HIST_N;
}

static void print_summary(const bc_fw_t *fw, int rc) {
    const bc_fw_counts_t *n = &fw->n;
    int i;
    printf("{\"program\": \"bc_fw\", \"transport\": \"%s\", \"mode\": \"%s\", \"exit\": %d, "
           "\"precision\": \"%s\", \"horizon\": %d, ",
           fw->opt.transport == BC_FW_LCM ? "lcm" : "can",
           fw->opt.realtime ? "realtime" : "lockstep", rc, BC_REAL_IS_FLOAT ? "float" : "double",
           fw->cfg.mpc.horizon);
    printf("\"steps\": %u, \"rx_state\": %u, \"rx_ref\": %u, \"tx_cmd\": %u, "
           "\"tx_status\": %u, \"tx_fail\": %u, ",
           n->steps, n->rx_state, n->rx_ref, n->tx_cmd, n->tx_status, n->tx_fail);
    printf("\"rejected\": {\"bad_fingerprint\": %u, \"truncated\": %u, \"oversize\": %u, "
           "\"out_of_range\": %u, \"stale\": %u, \"duplicate\": %u, \"can_bad_dlc\": %u, "
           "\"can_special\": %u, \"can_bad_id\": %u, \"can_foreign_cmd\": %u, "
           "\"can_incomplete\": %u}, ",
           n->bad_fingerprint, n->truncated, n->oversize, n->out_of_range, n->stale,
           n->duplicate, n->can_bad_dlc, n->can_special, n->can_bad_id, n->can_foreign_cmd,
           n->can_incomplete);
    printf("\"core_rejects\": {");
    for (i = 1; i < BC_REJ_N; i++)
        printf("%s\"%d\": %u", i > 1 ? ", " : "", i, fw->ctrl.isr.rejects[i]);
    printf("}, \"realtime\": {\"ticks\": %u, \"no_input\": %u, \"superseded\": %u, "
           "\"deadline_miss\": %u, \"rt_priority\": %d, \"rt_status\": %d, "
           "\"wake_late_us\": {\"p50\": %.0f, \"p99\": %.0f, \"p999\": %.0f, \"max\": %.0f}}, ",
           n->ticks, n->no_input, n->superseded, n->deadline_miss, fw->opt.rt_priority,
           fw->rt_status, hist_pct(fw->late_hist, 50.0), hist_pct(fw->late_hist, 99.0),
           hist_pct(fw->late_hist, 99.9), fw->late_us_max);
    printf("\"tick_us\": {\"p50\": %.0f, \"p99\": %.0f, \"p999\": %.0f, \"max\": %.0f}, ",
           hist_pct(fw->hist, 50.0), hist_pct(fw->hist, 99.0), hist_pct(fw->hist, 99.9),
           fw->tick_us_max);
    printf("\"watchdog_us\": %u, ", fw->cfg.watchdog_us);
    printf("\"final_mode\": \"%s\", \"final_faults\": %u, \"uptime_s\": %.3f}\n",
           bc_mode_str((int)fw->ctrl.isr.mode), fw->ctrl.isr.faults,
           (double)(bc_hal_now_us() - fw->t_start_us) * 1e-6);
    fflush(stdout);
}

static void usage(void) {
    fprintf(stderr,
            "usage: bc_fw --transport lcm|can [--lcm-url URL] [--channel-prefix P]\n"
            "             [--can-if IF] [--mode lockstep|realtime] [--solver newton|ngd]\n"
            "             [--horizon P] [--mpc-period N] [--mpc-iters N] [--status-div N]\n"
            "             [--run-s S] [--idle-exit-s S] [--rt-priority N]\n");
}

static int parse_int(const char *s, int lo, int hi, int *out) {
    char *end;
    long v = strtol(s, &end, 10);
    if (*s == '\0' || *end != '\0' || v < lo || v > hi) return -1;
    *out = (int)v;
    return 0;
}

static int parse_args(int argc, char **argv, bc_fw_opts_t *o) {
    int i;
    o->transport = -1;
    o->realtime = 0;
    o->lcm_url = "udpm://239.255.76.67:7667?ttl=0";
    o->chan_prefix = "TPM_";
    o->can_if = "vcan0";
    o->status_div = 0;
    o->solver = 0;
    o->horizon = 20;
    o->mpc_period = 1;
    o->mpc_iters = 0;
    o->run_s = 0.0;
    o->idle_exit_s = 0.0;
    o->rt_priority = 0;
    for (i = 1; i < argc; i++) {
        const char *a = argv[i], *v = i + 1 < argc ? argv[i + 1] : NULL;
        int bad = 0;
        if (!strcmp(a, "-h") || !strcmp(a, "--help")) { usage(); exit(0); }
        if (!v) { fprintf(stderr, "bc_fw: %s needs a value\n", a); return -1; }
        if (!strcmp(a, "--transport")) {
            if (!strcmp(v, "lcm")) o->transport = BC_FW_LCM;
            else if (!strcmp(v, "can")) o->transport = BC_FW_CAN;
            else bad = 1;
        } else if (!strcmp(a, "--mode")) {
            if (!strcmp(v, "lockstep")) o->realtime = 0;
            else if (!strcmp(v, "realtime")) o->realtime = 1;
            else bad = 1;
        } else if (!strcmp(a, "--lcm-url")) o->lcm_url = v;
        else if (!strcmp(a, "--channel-prefix")) o->chan_prefix = v;
        else if (!strcmp(a, "--can-if")) o->can_if = v;
        else if (!strcmp(a, "--solver")) {
            if (!strcmp(v, "newton")) o->solver = 0;
            else if (!strcmp(v, "ngd")) o->solver = 1;
            else bad = 1;
        } else if (!strcmp(a, "--horizon")) bad = parse_int(v, 1, BC_P_MAX, &o->horizon);
        else if (!strcmp(a, "--mpc-period")) bad = parse_int(v, 1, 1000, &o->mpc_period);
        else if (!strcmp(a, "--mpc-iters")) bad = parse_int(v, 0, 100, &o->mpc_iters);
        else if (!strcmp(a, "--status-div")) bad = parse_int(v, 1, 100000, &o->status_div);
        else if (!strcmp(a, "--run-s")) o->run_s = atof(v);
        else if (!strcmp(a, "--idle-exit-s")) o->idle_exit_s = atof(v);
        else if (!strcmp(a, "--rt-priority")) bad = parse_int(v, 0, 99, &o->rt_priority);
        else { fprintf(stderr, "bc_fw: unknown option %s\n", a); usage(); return -1; }
        if (bad) { fprintf(stderr, "bc_fw: bad value for %s: %s\n", a, v); return -1; }
        i++;
    }
    if (o->transport < 0) { usage(); return -1; }
    if (o->status_div == 0) o->status_div = o->realtime ? 10 : 1;
    return 0;
}

static bc_fw_t g_fw;  /* large (the core's workspace): static, not on the stack */

int main(int argc, char **argv) {
    bc_fw_t *fw = &g_fw;
    int rc;
    if (parse_args(argc, argv, &fw->opt) != 0) return 2;
    /* The same configuration as the in-process shim (bc_shim_init), so lock-step runs
     * reproduce the in-process trajectories. */
    bc_ctrl_cfg_default(&fw->cfg);
    fw->cfg.mpc.solver = fw->opt.solver ? BC_SOLVER_NGD : BC_SOLVER_NEWTON;
    fw->cfg.mpc.horizon = fw->opt.horizon;
    fw->cfg.mpc_period_ticks = fw->opt.mpc_period;
    if (fw->opt.mpc_iters > 0) fw->cfg.mpc_iters_tick = fw->opt.mpc_iters;
    if (bc_ctrl_init(&fw->ctrl, &fw->cfg) != BC_OK) {
        fprintf(stderr, "bc_fw: controller configuration rejected: %s out of range\n",
                bc_cfg_field_str(fw->ctrl.cfg_field));
        return 2;
    }
    fw->h_ref = BC_R(0.9);
    fw->th_ref = BC_R(1.5707963267948966);
    fw->enable = 0;  /* STANDBY (damping) until a reference requests BALANCE */
    bc_hal_signals_install();
    fw->rt_status = 1;
    if (fw->opt.realtime && fw->opt.rt_priority > 0) {
        fw->rt_status = bc_hal_rt_setup(fw->opt.rt_priority);
        if (fw->rt_status != 0)
            fprintf(stderr, "bc_fw: SCHED_FIFO %d not available (%d): normal scheduling\n",
                    fw->opt.rt_priority, fw->rt_status);
    }
    fw->t_start_us = fw->t_last_rx_us = bc_hal_now_us();
    rc = fw->opt.transport == BC_FW_LCM ? bc_fw_run_lcm(fw) : bc_fw_run_can(fw);
    print_summary(fw, rc);
    return rc;
}
