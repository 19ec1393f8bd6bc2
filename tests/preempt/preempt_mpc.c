/* Preemption test of the split form (bc_ctrl.h): the 1 kHz interrupt run at every
 * instruction boundary of bc_ctrl_mpc_step must give the output it gives before that MPC
 * step or after it, bit for bit, and nothing in between:
 *
 *   A = fast_step(state before the MPC step, next input)      old plan
 *   B = fast_step(state after the MPC step, next input)       new plan
 *   at instruction i of the MPC step: fast_step(live state, next input) in {A, B},
 *   A up to the plan's publication and B from it on (one switch, A then B).
 *
 * The injector (x86-64 Linux): the trap flag single-steps the MPC step; the SIGTRAP
 * handler, after each instruction, saves the controller, runs the interrupt's
 * bc_ctrl_fast_step on the live controller (seeing whatever the MPC task has half
 * written), compares its output, and restores the controller, so the MPC step goes on as
 * if the interrupt had not come (what it wrote is checked, not kept). The handler itself
 * runs untraced: the kernel clears the trap flag for it and sigreturn sets it again.
 *
 * The state makes what the MPC task hands the interrupt matter to the torque: the capture
 * point in the recovery band and moving out (the blend follows it at once, fast attack,
 * so every bit of the capture-point gain reaches the ID-QP), and the first tested step
 * rebuilds the MPC's ALIP prediction: the controller passes through STANDBY with the
 * stance 20 mm lower, so the filtered height reference restarts there, 10 times
 * mpc_z_tol from the height the prediction was built for. The second tested step is an
 * ordinary warm one. Only the public API (bc_ctrl.h) is used, so the test builds against
 * any version of the core (`make test-preempt PREEMPT_CORE=DIR`): on the core before the
 * race fix (commit 2456ee7) about half of the points of the rebuilding step are neither A
 * nor B, the first at instruction 103 (the interrupt's capture point used the new m, z,
 * omega with the old plan).
 *
 * Exit status 0 when every point is A or B in order; 1 otherwise; 77 when the injector
 * is not available (not x86-64 Linux). One line of counts on stdout. */
#define _GNU_SOURCE
#include <signal.h>
#include <stdio.h>
#include <string.h>
#include <math.h>
#include "bc_ctrl.h"

#if !defined(__x86_64__) || !defined(__linux__)
int main(void) {
    puts("preempt: the single-step injector needs x86-64 Linux; skipped");
    return 77;
}
#else
static bc_ctrl_cfg_t cfg;
static bc_ctrl_t live, saved, ref;
static bc_input_t in_next;
static bc_output_t out_a, out_b;
static volatile int armed;
static long n_points, n_a, n_b, n_neither, n_order, first_bad = -1;
static int seen_b;

static void isr_out(bc_ctrl_t *c, bc_output_t *o) {
    memset(o, 0, sizeof *o);
    bc_ctrl_fast_step(c, &in_next, o);
}

static void on_trap(int sig, siginfo_t *si, void *uc) {
    bc_output_t o;
    (void)sig; (void)si; (void)uc;
    if (!armed) return;
    memcpy(&saved, &live, sizeof live);
    isr_out(&live, &o);
    memcpy(&live, &saved, sizeof live);
    n_points++;
    if (!memcmp(&o, &out_a, sizeof o)) {
        n_a++;
        if (seen_b) n_order++;
    } else if (!memcmp(&o, &out_b, sizeof o)) {
        n_b++;
        seen_b = 1;
    } else {
        if (first_bad < 0) first_bad = n_points;
        n_neither++;
    }
}

static void tf_on(void) { __asm__ volatile("pushfq; orq $0x100, (%%rsp); popfq" ::: "memory", "cc"); }
static void tf_off(void) { __asm__ volatile("pushfq; andq $-257, (%%rsp); popfq" ::: "memory", "cc"); }

static void input(bc_input_t *in, uint32_t k, const real_t q[3], const real_t qd[3], real_t h,
                  int enable) {
    int i;
    in->seq = k + 1u;
    in->t_us = (k + 1u) * 1000u;
    for (i = 0; i < 3; i++) { in->q[i] = q[i]; in->qd[i] = qd[i]; }
    in->h_ref = h;
    in->th_ref = BC_R(1.5707963267948966);
    in->enable = enable;
}

/* Capture point (m) of an output: x_c + L / (m z omega), from the measured ALIP state. */
static double capture_point(const bc_output_t *o) {
    double m = (double)bc_model_total_mass(&cfg.model), z = (double)o->com[1];
    double w = sqrt((double)cfg.model.g / z);
    return (double)o->alip[0] + (double)o->alip[1] / (m * z * w);
}

/* One tested MPC step: A and B from copies, then the single-stepped live one. */
static void test_step(void) {
    memcpy(&ref, &live, sizeof live);
    isr_out(&ref, &out_a);
    memcpy(&ref, &live, sizeof live);
    bc_ctrl_mpc_step(&ref);
    isr_out(&ref, &out_b);
    seen_b = 0;
    armed = 1;
    tf_on();
    bc_ctrl_mpc_step(&live);
    armed = 0;
    tf_off();
}

int main(void) {
    struct sigaction sa;
    real_t q[3], q_low[3], qd[3] = { BC_R(0.0), BC_R(0.0), BC_R(0.0) }, qd_up[3];
    bc_output_t o;
    double cp = 0.0;
    uint32_t k;
    int steps = 0, differ = 0, j;
    const uint32_t warm = 20u, tested = 2u;
    memset(&sa, 0, sizeof sa);
    sa.sa_sigaction = on_trap;
    sa.sa_flags = SA_SIGINFO;
    sigemptyset(&sa.sa_mask);
    if (sigaction(SIGTRAP, &sa, NULL) != 0) { perror("sigaction"); return 2; }
    bc_ctrl_cfg_default(&cfg);
    if (bc_model_stance(&cfg.model, BC_R(0.9), q) != BC_OK
        || bc_model_stance(&cfg.model, BC_R(0.88), q_low) != BC_OK) return 2;
    /* An ankle rate that puts the capture point in the middle of the recovery band. */
    for (j = 0; j <= 200; j++) {
        qd[0] = (real_t)(0.01 * j);
        if (bc_ctrl_init(&live, &cfg) != BC_OK) return 2;
        input(&in_next, 0u, q, qd, BC_R(0.9), 1);
        isr_out(&live, &o);
        cp = capture_point(&o);
        if (fabs(cp) >= 0.5 * (double)(cfg.rec_cp_lo + cfg.rec_cp_hi)) break;
    }
    /* Faster in the tested ticks: the capture point moves out, the blend follows it at
     * once (fast attack), so its every bit reaches the torque. */
    for (j = 0; j < 3; j++) qd_up[j] = BC_R(1.2) * qd[j];
    if (bc_ctrl_init(&live, &cfg) != BC_OK) return 2;
    /* The split loop as on the MCU: BALANCE at 0.9 m, one STANDBY tick at 0.88 m, then
     * BALANCE there; the MPC steps after the last `tested` interrupts are tested. */
    for (k = 0u; k <= warm + tested; k++) {
        input(&in_next, k, k < warm ? q : q_low, k < warm ? qd : qd_up, BC_R(0.9), k != warm);
        isr_out(&live, &o);
        if (k > warm && o.mode != BC_MODE_BALANCE) {
            printf("preempt: not in BALANCE (mode %d)\n", o.mode);
            return 2;
        }
        input(&in_next, k + 1u, q_low, qd_up, BC_R(0.9), 1);
        if (k < warm) bc_ctrl_mpc_step(&live);
        if (k <= warm) continue;     /* no MPC request from the STANDBY tick */
        test_step();
        differ += memcmp(&out_a, &out_b, sizeof out_a) != 0;
        steps++;
    }
    printf("preempt: %ld interrupt points in %d MPC steps (capture point %.3f m, %d steps "
           "change the output): %ld old plan, %ld new plan, %ld neither (first at point %ld),"
           " %ld old after new\n", n_points, steps, cp, differ, n_a, n_b, n_neither,
           first_bad, n_order);
    if (n_points < 1000L * steps || differ < steps) {
        puts("preempt: the test did not exercise the hand-off");
        return 1;
    }
    return n_neither == 0 && n_order == 0 ? 0 : 1;
}
#endif
