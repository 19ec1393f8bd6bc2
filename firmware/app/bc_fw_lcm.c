/* LCM transport of bc_fw: subscribes to <prefix>STATE (tpm.joint_state_t) and <prefix>REF
 * (tpm.reference_t), publishes <prefix>CMD (tpm.joint_command_t) and <prefix>STATUS
 * (tpm.controller_status_t).
 *
 * Raw subscriptions, decoded here rather than by the generated typed handlers (which only
 * print a decode error): the fingerprint (first 8 bytes, big-endian) is compared first,
 * then the length against the type's fixed size, then lcm-gen's decoder runs, so every
 * rejection has its own counter. Status is published before the command of the same tick,
 * so a bench waiting for the command already holds that tick's status. */
#include <stdio.h>
#include <string.h>

#include <lcm/lcm.h>

#include "bc_fw.h"
#include "bc_hal.h"
#include "tpm_joint_state_t.h"
#include "tpm_joint_command_t.h"
#include "tpm_reference_t.h"
#include "tpm_controller_status_t.h"

#define CHAN_MAX 64

typedef struct {
    bc_fw_t *fw;
    lcm_t *lcm;
    char ch_state[CHAN_MAX], ch_cmd[CHAN_MAX], ch_ref[CHAN_MAX], ch_status[CHAN_MAX];
    int pending;               /* real-time: a valid sample waits for the next tick */
    tpm_joint_state_t last;    /* newest accepted sample */
    int64_t ans_utime, ans_seq;/* sample the latest output answers */
    int64_t ref_utime;
    int have_ref;
} lcm_ctx_t;

/* 0 ok, else the counter already bumped. */
static int check_header(bc_fw_t *fw, const lcm_recv_buf_t *rb, int64_t hash, int size) {
    const uint8_t *b = (const uint8_t *)rb->data;
    uint64_t h = 0;
    int i;
    if (rb->data_size < 8) { fw->n.truncated++; return -1; }
    for (i = 0; i < 8; i++) h = (h << 8) | b[i];
    if (h != (uint64_t)hash) { fw->n.bad_fingerprint++; return -1; }
    if ((int)rb->data_size < size) { fw->n.truncated++; return -1; }
    if ((int)rb->data_size > size) { fw->n.oversize++; return -1; }
    return 0;
}

static void publish_tick(lcm_ctx_t *x) {
    bc_fw_t *fw = x->fw;
    const bc_output_t *o = &fw->out;
    tpm_joint_command_t c;
    int i;
    if (fw->opt.status_div > 0
        && (fw->n.steps + fw->n.no_input) % (uint32_t)fw->opt.status_div == 0u) {
        tpm_controller_status_t s;
        memset(&s, 0, sizeof s);
        s.utime = x->ans_utime;
        s.seq = x->ans_seq;
        s.alip[0] = (double)o->alip[0]; s.alip[1] = (double)o->alip[1];
        s.plan[0] = (double)o->plan[0]; s.plan[1] = (double)o->plan[1];
        s.faults = (int32_t)o->faults;
        s.mode = (int8_t)o->mode;
        s.n_bad_fingerprint = (int32_t)fw->n.bad_fingerprint;
        s.n_truncated = (int32_t)(fw->n.truncated + fw->n.oversize);
        s.n_out_of_range = (int32_t)fw->n.out_of_range;
        s.n_stale = (int32_t)fw->n.stale;
        s.n_duplicate = (int32_t)fw->n.duplicate;
        s.tick_us = fw->tick_us;
        s.mpc_us = 0.0;  /* the whole step is timed in tick_us; MPC not timed separately */
        if (tpm_controller_status_t_publish(x->lcm, x->ch_status, &s) == 0) fw->n.tx_status++;
        else fw->n.tx_fail++;
    }
    memset(&c, 0, sizeof c);
    c.utime = x->ans_utime;
    c.seq = x->ans_seq;
    for (i = 0; i < 3; i++) c.tau[i] = (double)o->tau[i];
    c.mode = (int8_t)o->mode;
    c.mpc_code = (int8_t)o->mpc_code;
    c.mpc_iters = (int16_t)(o->mpc_iters > 32767 ? 32767 : o->mpc_iters);
    c.mpc_grad_norm = (double)o->mpc_grad_norm;
    c.faults = (int32_t)o->faults;
    if (tpm_joint_command_t_publish(x->lcm, x->ch_cmd, &c) == 0) fw->n.tx_cmd++;
    else fw->n.tx_fail++;
}

static void step_on(lcm_ctx_t *x, const tpm_joint_state_t *m) {
    x->ans_utime = m->utime;
    x->ans_seq = m->seq;
    /* The core takes 32-bit seq and time stamps (it handles their wrap-around). */
    bc_fw_step(x->fw, (uint32_t)(uint64_t)m->seq, (uint32_t)(uint64_t)m->utime, m->q, m->qd);
}

static void on_state(const lcm_recv_buf_t *rb, const char *ch, void *user) {
    lcm_ctx_t *x = (lcm_ctx_t *)user;
    bc_fw_t *fw = x->fw;
    tpm_joint_state_t m;
    memset(&m, 0, sizeof m);  /* fixed-size type: encoded_size reads no field */
    int r;
    (void)ch;
    if (check_header(fw, rb, __tpm_joint_state_t_get_hash(),
                     tpm_joint_state_t_encoded_size(&m)) != 0) return;
    if (tpm_joint_state_t_decode(rb->data, 0, (int)rb->data_size, &m) < 0) {
        fw->n.truncated++;
        return;
    }
    if (!bc_fw_state_ok(fw, m.q, m.qd)) { fw->n.out_of_range++; return; }
    r = bc_fw_seq_check(&fw->seq, m.seq, m.utime);
    if (r == 1) { fw->n.duplicate++; return; }
    if (r == 2) { fw->n.stale++; return; }
    if (r == 3) { fw->n.out_of_range++; return; }
    bc_fw_seq_accept(&fw->seq, m.seq, m.utime);
    fw->n.rx_state++;
    fw->t_last_rx_us = bc_hal_now_us();
    if (!fw->opt.realtime) {
        step_on(x, &m);
        publish_tick(x);
        return;
    }
    if (x->pending) fw->n.superseded++;
    x->pending = 1;
    x->last = m;
}

static void on_ref(const lcm_recv_buf_t *rb, const char *ch, void *user) {
    lcm_ctx_t *x = (lcm_ctx_t *)user;
    bc_fw_t *fw = x->fw;
    tpm_reference_t m;
    memset(&m, 0, sizeof m);
    (void)ch;
    if (check_header(fw, rb, __tpm_reference_t_get_hash(),
                     tpm_reference_t_encoded_size(&m)) != 0) return;
    if (tpm_reference_t_decode(rb->data, 0, (int)rb->data_size, &m) < 0) {
        fw->n.truncated++;
        return;
    }
    /* References carry no seq: their send time orders them (a resend has the same one). */
    if (x->have_ref && m.utime == x->ref_utime) { fw->n.duplicate++; return; }
    if (x->have_ref && m.utime < x->ref_utime) { fw->n.stale++; return; }
    if (bc_fw_set_ref(fw, m.h_ref, m.torso_ref, m.mode_request) != 0) return;
    x->have_ref = 1;
    x->ref_utime = m.utime;
}

/* Handles every message that is already waiting (non-blocking). */
static int drain(lcm_ctx_t *x, int fd) {
    int k, r;
    for (k = 0; k < 10000; k++) {
        r = bc_hal_wait_readable(fd, 0);
        if (r <= 0) return r;
        if (lcm_handle(x->lcm) != 0) return -1;
    }
    return 0;
}

static int run_lockstep(lcm_ctx_t *x, int fd) {
    while (!bc_fw_should_stop(x->fw)) {
        int r = bc_hal_wait_readable(fd, 100000);  /* wake up for signals and time limits */
        if (r < 0) return 1;
        if (r > 0 && lcm_handle(x->lcm) != 0) return 1;
    }
    return 0;
}

static int run_realtime(lcm_ctx_t *x, int fd) {
    bc_fw_t *fw = x->fw;
    const uint64_t period = fw->cfg.tick_us;
    uint64_t next = bc_hal_now_us() + period;
    int started = 0;
    while (!bc_fw_should_stop(fw)) {
        bc_hal_sleep_until_us(next);
        bc_fw_note_wake(fw, next, bc_hal_now_us());
        if (drain(x, fd) < 0) return 1;
        fw->n.ticks++;
        if (x->pending) {
            x->pending = 0;
            started = 1;
            step_on(x, &x->last);
        } else if (started) {
            bc_fw_no_input(fw);  /* watchdog time from bc_fw's tick count */
        }
        if (started) publish_tick(x);  /* nothing to answer before the first sample */
        if (bc_hal_next_deadline(&next, period)) fw->n.deadline_miss++;
    }
    return 0;
}

int bc_fw_run_lcm(bc_fw_t *fw) {
    lcm_ctx_t x;
    int fd, rc;
    memset(&x, 0, sizeof x);
    x.fw = fw;
    snprintf(x.ch_state, CHAN_MAX, "%sSTATE", fw->opt.chan_prefix);
    snprintf(x.ch_cmd, CHAN_MAX, "%sCMD", fw->opt.chan_prefix);
    snprintf(x.ch_ref, CHAN_MAX, "%sREF", fw->opt.chan_prefix);
    snprintf(x.ch_status, CHAN_MAX, "%sSTATUS", fw->opt.chan_prefix);
    x.lcm = lcm_create(fw->opt.lcm_url);
    if (!x.lcm) {
        fprintf(stderr, "bc_fw: lcm_create(%s) failed (no multicast route? run inside "
                        "tools/netns_run.sh)\n", fw->opt.lcm_url);
        return 3;
    }
    lcm_subscribe(x.lcm, x.ch_state, on_state, &x);
    lcm_subscribe(x.lcm, x.ch_ref, on_ref, &x);
    fd = lcm_get_fileno(x.lcm);
    fprintf(stderr, "bc_fw: ready (lcm %s, %s)\n", fw->opt.lcm_url,
            fw->opt.realtime ? "realtime" : "lockstep");
    rc = fw->opt.realtime ? run_realtime(&x, fd) : run_lockstep(&x, fd);
    lcm_destroy(x.lcm);
    return rc;
}
