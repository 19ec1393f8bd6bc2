/* CAN transport of bc_fw: the controller is the bus master of three MIT motor drivers
 * (IDs 1..3 = ankle, knee, hip; bc_msg.h). It puts them in motor mode (special frame ..FC,
 * repeated every 100 ms until they answer), then streams MIT commands with kp = kd = 0,
 * p_des = v_des = 0 and t_ff = the joint torque; the replies (position, velocity) are its
 * encoders. On exit it sends the exit-motor-mode frames (..FD).
 *
 * Reply sets: the master commands motors 1, 2, 3 in that order and each motor answers
 * every command, so a reply of motor 1 opens a set and the set is complete with one valid
 * reply of each motor. A second reply of a motor inside a set is a duplicate (ignored); a
 * motor-1 reply while a set is open abandons that set (counted), so a lost frame costs one
 * tick, never a permanent skew between joints.
 *
 * Lock-step: each complete set is one bc_ctrl_step (seq = set number, t_us = 1000 * set
 * number: the bench steps 1 ms per set) and one command set. Real-time: 1 kHz ticks on the
 * local clock; the newest complete set since the last tick is used, else bc_ctrl_no_input.
 * Every frame is classified before use: a special frame anywhere on the bus (another
 * master, or a collision), a command frame we did not send, a wrong DLC, a reply whose
 * byte 0 disagrees with its ID, a reference with a bad field or an old seq are counted by
 * reason and change no state. */
#include <stdio.h>
#include <string.h>

#include "bc_fw.h"
#include "bc_hal.h"

typedef struct {
    bc_fw_t *fw;
    bc_msg_cfg_t mc;
    int fd;
    unsigned have;             /* bit m-1: motor m in the open set */
    double q[3], qd[3];        /* open set */
    int pending;               /* real-time: a complete set waits for the tick */
    double pq[3], pqd[3];      /* the pending set */
    uint32_t sets;             /* complete sets taken (the core's seq) */
    int have_ref;
    uint16_t ref_seq;
    uint16_t status_seq;
    int entered;               /* a reply has been seen since the enter frames */
} can_ctx_t;

static void send(can_ctx_t *x, const bc_can_frame_t *f) {
    if (bc_hal_can_send(x->fd, f) != 0) x->fw->n.tx_fail++;
}

static void send_special(can_ctx_t *x, bc_msg_special_t kind) {
    bc_can_frame_t f;
    int m;
    for (m = 1; m <= BC_MSG_N_MOTORS; m++) {
        if (bc_msg_pack_special(m, kind, &f) == BC_OK) send(x, &f);
    }
}

static void publish_tick(can_ctx_t *x) {
    bc_fw_t *fw = x->fw;
    const bc_output_t *o = &fw->out;
    bc_can_frame_t f;
    int m;
    if (fw->opt.status_div > 0
        && (fw->n.steps + fw->n.no_input) % (uint32_t)fw->opt.status_div == 0u) {
        bc_msg_status_t st;
        st.mode = (uint8_t)o->mode;
        st.mpc_code = (int8_t)o->mpc_code;
        st.mpc_iters = (uint16_t)(o->mpc_iters < 0 ? 0 : o->mpc_iters);
        st.faults = o->faults;
        st.seq = x->status_seq++;
        if (bc_msg_pack_status(&st, &f) == BC_OK) { send(x, &f); fw->n.tx_status++; }
    }
    for (m = 1; m <= BC_MSG_N_MOTORS; m++) {
        bc_msg_cmd_t c;
        c.p_des = BC_R(0.0);
        c.v_des = BC_R(0.0);
        c.kp = BC_R(0.0);
        c.kd = BC_R(0.0);
        c.t_ff = o->tau[m - 1];
        if (bc_msg_pack_cmd(&x->mc, m, &c, &f) == BC_OK) { send(x, &f); fw->n.tx_cmd++; }
        else fw->n.tx_fail++;
    }
}

static void on_set(can_ctx_t *x) {
    bc_fw_t *fw = x->fw;
    if (!bc_fw_state_ok(fw, x->q, x->qd)) { fw->n.out_of_range++; return; }
    fw->n.rx_state++;
    fw->t_last_rx_us = bc_hal_now_us();
    if (!fw->opt.realtime) {
        bc_fw_step(fw, x->sets, x->sets * 1000u, x->q, x->qd);
        x->sets++;
        publish_tick(x);
        return;
    }
    if (x->pending) fw->n.superseded++;
    memcpy(x->pq, x->q, sizeof x->q);
    memcpy(x->pqd, x->qd, sizeof x->qd);
    x->pending = 1;
}

static void on_reply(can_ctx_t *x, const bc_can_frame_t *f) {
    bc_fw_t *fw = x->fw;
    bc_msg_reply_t r;
    int err = bc_msg_unpack_reply(&x->mc, f, &r);
    unsigned bit;
    if (err == BC_ERR_MSG_DLC) { fw->n.can_bad_dlc++; return; }
    if (err != BC_OK) { fw->n.can_bad_id++; return; }
    x->entered = 1;
    bit = 1u << (r.motor - 1);
    if (r.motor == 1 && x->have) {
        fw->n.can_incomplete++;
        x->have = 0;
    }
    if (x->have & bit) { fw->n.duplicate++; return; }
    if (r.motor != 1 && !(x->have & 1u)) {
        /* Joints 2 and 3 before joint 1 of a set: the rest of an abandoned set. */
        fw->n.stale++;
        return;
    }
    x->have |= bit;
    x->q[r.motor - 1] = (double)r.p;
    x->qd[r.motor - 1] = (double)r.v;
    if (x->have == 7u) {
        x->have = 0;
        on_set(x);
    }
}

static void on_ref(can_ctx_t *x, const bc_can_frame_t *f) {
    bc_fw_t *fw = x->fw;
    bc_msg_ref_t r;
    int err = bc_msg_unpack_ref(&x->mc, f, &r);
    uint16_t d;
    if (err == BC_ERR_MSG_DLC) { fw->n.can_bad_dlc++; return; }
    if (err != BC_OK) { fw->n.out_of_range++; return; }
    d = (uint16_t)(r.seq - x->ref_seq);
    if (x->have_ref && d == 0u) { fw->n.duplicate++; return; }
    if (x->have_ref && d >= 0x8000u) { fw->n.stale++; return; }
    if (bc_fw_set_ref(fw, (double)r.h_ref, (double)r.torso_ref, r.mode_request) != 0) return;
    x->have_ref = 1;
    x->ref_seq = r.seq;
}

static void on_frame(can_ctx_t *x, const bc_can_frame_t *f) {
    bc_fw_t *fw = x->fw;
    if (bc_msg_special_kind(f) != BC_MSG_SPECIAL_NONE) { fw->n.can_special++; return; }
    if (f->id >= BC_MSG_ID_CMD(1) && f->id <= BC_MSG_ID_CMD(BC_MSG_N_MOTORS)) {
        fw->n.can_foreign_cmd++;
        return;
    }
    if (f->id == BC_MSG_ID_REF) { on_ref(x, f); return; }
    if (f->id == BC_MSG_ID_REPLY_STOCK
        || (f->id >= BC_MSG_ID_REPLY(1) && f->id <= BC_MSG_ID_REPLY(BC_MSG_N_MOTORS))) {
        on_reply(x, f);
        return;
    }
    /* Anything else was filtered out by the socket. */
}

static int drain(can_ctx_t *x) {
    bc_can_frame_t f;
    int k, r;
    for (k = 0; k < 10000; k++) {
        r = bc_hal_can_recv(x->fd, &f);
        if (r <= 0) return r;
        on_frame(x, &f);
    }
    return 0;
}

static int run_lockstep(can_ctx_t *x) {
    uint64_t last_enter = bc_hal_now_us();
    while (!bc_fw_should_stop(x->fw)) {
        int r = bc_hal_wait_readable(x->fd, 100000);
        if (r < 0) return 1;
        if (r > 0 && drain(x) < 0) return 1;
        if (!x->entered && bc_hal_now_us() - last_enter > 100000u) {
            send_special(x, BC_MSG_SPECIAL_ENTER);
            last_enter = bc_hal_now_us();
        }
    }
    return 0;
}

static int run_realtime(can_ctx_t *x) {
    bc_fw_t *fw = x->fw;
    const uint64_t period = fw->cfg.tick_us;
    uint64_t next = bc_hal_now_us() + period, last_enter = bc_hal_now_us();
    int started = 0;
    while (!bc_fw_should_stop(fw)) {
        uint64_t now;
        bc_hal_sleep_until_us(next);
        bc_fw_note_wake(fw, next, bc_hal_now_us());
        if (drain(x) < 0) return 1;
        fw->n.ticks++;
        now = bc_hal_now_us();
        if (x->pending) {
            x->pending = 0;
            started = 1;
            bc_fw_step(fw, x->sets, (uint32_t)now, x->pq, x->pqd);
            x->sets++;
            publish_tick(x);
        } else if (started) {
            bc_fw_no_input(fw);  /* watchdog time from bc_fw's tick count */
            publish_tick(x);  /* keep the drivers fed: they answer every command */
        } else if (now - last_enter > 100000u) {
            send_special(x, BC_MSG_SPECIAL_ENTER);
            last_enter = now;
        }
        if (bc_hal_next_deadline(&next, period)) fw->n.deadline_miss++;
    }
    return 0;
}

int bc_fw_run_can(bc_fw_t *fw) {
    static can_ctx_t x;
    uint32_t ids[8];
    int n = 0, m, rc;
    memset(&x, 0, sizeof x);
    x.fw = fw;
    bc_msg_cfg_default(&x.mc);
    if (bc_msg_cfg_check(&x.mc) != BC_OK) return 2;
    for (m = 1; m <= BC_MSG_N_MOTORS; m++) ids[n++] = BC_MSG_ID_REPLY(m);
    for (m = 1; m <= BC_MSG_N_MOTORS; m++) ids[n++] = BC_MSG_ID_CMD(m);  /* other masters */
    ids[n++] = BC_MSG_ID_REPLY_STOCK;
    ids[n++] = BC_MSG_ID_REF;
    x.fd = bc_hal_can_open(fw->opt.can_if, ids, n);
    if (x.fd < 0) return 3;
    fprintf(stderr, "bc_fw: ready (can %s, %s)\n", fw->opt.can_if,
            fw->opt.realtime ? "realtime" : "lockstep");
    send_special(&x, BC_MSG_SPECIAL_ENTER);
    rc = fw->opt.realtime ? run_realtime(&x) : run_lockstep(&x);
    send_special(&x, BC_MSG_SPECIAL_EXIT);  /* the drivers drop to zero torque */
    bc_hal_can_close(x.fd);
    return rc;
}
