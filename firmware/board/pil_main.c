/* PIL image (make pil, docs/pil.md): the controller on the emulated Cortex-M4F (QEMU
 * mps2-an386, float32) in the split form an MCU runs, talking the MIT CAN protocol of
 * firmware/msg as SLCAN lines over UART0 to the bench (sim_bridge/pil.py).
 *
 *   SysTick ISR, 1 kHz: bc_ctrl_fast_step on the newest reply set (estimator, ID-QP with
 *     the published plan, safety), then the status, timing and three command frames.
 *   main loop: bc_ctrl_mpc_step whenever the ISR asked for one, else WFI. The ISR
 *     preempts it wherever it is: the hand-off of bc_ctrl.h is exercised for real.
 *
 * Lock-step. The firmware's clock is SysTick at 25 MHz (a reload of 24 999 is one 1 ms
 * tick), and under `-icount` emulated time is the instruction count, so a run is
 * deterministic as long as the bench's wall time never reaches the firmware's clock. The
 * ISR's exchange with the bench (send the commands, wait for the next reply set) runs
 * with SysTick stopped (CSR.ENABLE = 0 holds the counter): on the MCU this is the CAN
 * peripheral, whose frames are in its mailboxes by the time the ISR looks; here it costs
 * no firmware time. Then the MPC resumes and the next ISR comes exactly 1 ms of firmware
 * time after the last, at the same instruction of the MPC in every run.
 *
 * Self-timing, in SysTick counts (40 ns each; with -icount shift=3, 5 instructions):
 *   isr     tick boundary -> commands ready (entry latency, fast step, packing)
 *   mpc     response time of one bc_ctrl_mpc_step: start -> end in firmware time,
 *           preemptions by the ISR included
 *   deadline miss: an ISR finds the MPC step asked for by the previous ISR unfinished
 *           (the plan it uses is one tick older than it should be); an ISR overrun: the
 *           SysTick counter wrapped before the ISR's commands were ready.
 *
 *   plan age: ticks from the snapshot the MPC step solved to the tick that uses its plan
 *           (1 in the split form when every step makes its deadline).
 *
 * Timing frame, PIL only (not a robot-bus frame, so not in can/tpm.dbc), ID 0x7E0, DLC 8,
 * big-endian, sent before the command frames of each tick:
 *   byte 0-1 isr counts (uint16)        byte 5   bits 0-2 flags: 0 deadline miss, 1 no
 *   byte 2-4 mpc counts of the step              input (bc_ctrl_no_input), 2 ISR overrun;
 *            finished since the last             bits 4-7 plan age (ticks, 15 = 15 or
 *            frame, 0 if none (uint24,           more or no plan yet)
 *            saturated)                  byte 6-7 tick number (uint16, wraps)
 *
 * Cycle regions (the QEMU plugin, tools/qemu_plugin): bc_mark_isr_* span the interrupt's
 * work up to its commands (not the lock-step exchange), bc_mark_task_* one MPC step of
 * the main loop (an interrupt inside it is counted in it: a response time), and
 * bc_mark_hold_* the exchange, which the plugin takes out of every region around it (the
 * firmware's clock is stopped there). The core is linked with its own markers
 * (BC_WCET_MARKS: tick = the fast step, mpc, est, idqp).
 *
 * SLCAN commands: O (open), S/s (bit rate) are acknowledged with CR; C (close) ends the
 * run: exit-motor-mode frames, then one JSON line of counters over semihosting, exit 0. */
#include <stdint.h>
#include <string.h>
#include "bc_ctrl.h"
#include "bc_msg.h"
#include "bc_board.h"
#include "bc_semihost.h"
#include "bc_systick.h"
#include "bc_uart_cmsdk.h"
#include "bc_slcan.h"

#define PIL_UART        BC_UART0_BASE
#define PIL_TICK_COUNTS 25000u          /* SysTick counts per 1 ms tick (25 MHz) */
#define PIL_ID_TIMING   0x7E0u
#define PIL_FLAG_MISS     0x1u
#define PIL_FLAG_NO_INPUT 0x2u
#define PIL_FLAG_OVERRUN  0x4u

static bc_ctrl_cfg_t cfg;
static bc_ctrl_t ctrl;
static bc_msg_cfg_t mc;
static bc_slcan_rx_t rx;
static bc_output_t out;

/* Receive side: filled only inside the ISR's exchange (and before SysTick starts). */
static unsigned have;                   /* bit m-1: motor m in the open reply set */
static real_t set_q[BC_NQ], set_qd[BC_NQ];
static int set_ready;                   /* a complete set waits for the next tick */
static real_t in_q[BC_NQ], in_qd[BC_NQ];
static real_t h_ref = BC_R(0.9), th_ref = BC_R(1.5707963267948966);
static int enable, have_ref;
static uint16_t ref_seq, status_seq;

/* ISR <-> main loop (single core: aligned words, written by one side each). */
static volatile uint32_t mpc_req, mpc_done;   /* ISR counts requests, main the finished */
static volatile uint32_t fw_ticks;            /* ISRs run: firmware time in ms */
static volatile int stop;                     /* C seen: the run is over */
static volatile int reset_req;                /* a reference asked to clear the faults */
static volatile uint32_t mpc_last_counts;     /* finished since the last timing frame */
static volatile uint32_t req_tick;            /* tick whose snapshot the request is for */
static volatile uint32_t plan_tick;           /* tick whose snapshot the plan came from */
static volatile int have_plan;

#define BC_PIL_MARK(name) __attribute__((noipa)) void name(void) { __asm__ volatile(""); }
void bc_mark_isr_begin(void);
void bc_mark_isr_end(void);
void bc_mark_task_begin(void);
void bc_mark_task_end(void);
BC_PIL_MARK(bc_mark_isr_begin)
BC_PIL_MARK(bc_mark_isr_end)
BC_PIL_MARK(bc_mark_task_begin)
BC_PIL_MARK(bc_mark_task_end)
void bc_mark_hold_begin(void);
void bc_mark_hold_end(void);
BC_PIL_MARK(bc_mark_hold_begin)
BC_PIL_MARK(bc_mark_hold_end)

static struct {
    uint32_t steps, no_input, mpc_steps, misses, overruns;
    uint32_t isr_max, mpc_max;
    uint32_t rx_frames, rx_bad, rx_other, rx_rejected;
} st;

void SysTick_Handler(void);

/* Firmware time in SysTick counts since the clock started (wraps after 171 s; only
 * differences are used). Retries if a tick boundary passes during the read. */
static uint32_t fw_now(void) {
    uint32_t t, v;
    do {
        t = fw_ticks;
        v = BC_SYST_CVR;
    } while (t != fw_ticks);
    return t * PIL_TICK_COUNTS + (PIL_TICK_COUNTS - 1u - v);
}

static void put_line(const char *s, int n) { bc_uart_write(PIL_UART, s, n); }

static void send_frame(const bc_can_frame_t *f) {
    char buf[BC_SLCAN_FRAME_CHARS];
    int n = bc_slcan_format(f, buf);
    if (n > 0) put_line(buf, n);
}

static void send_special(bc_msg_special_t kind) {
    bc_can_frame_t f;
    int m;
    for (m = 1; m <= BC_MSG_N_MOTORS; m++)
        if (bc_msg_pack_special(m, kind, &f) == BC_OK) send_frame(&f);
}

/* The reference frame, checked as bc_fw_set_ref does: a value the core would reject is
 * ignored here (counted), so it never reaches the core's rejected-sample streak. */
static void on_ref(const bc_can_frame_t *f) {
    bc_msg_ref_t r;
    const real_t pi_2 = BC_R(1.5707963267948966);
    if (bc_msg_unpack_ref(&mc, f, &r) != BC_OK) { st.rx_rejected++; return; }
    if (have_ref && (uint16_t)(r.seq - ref_seq) >= 0x8000u) { st.rx_rejected++; return; }
    if (have_ref && r.seq == ref_seq) return;
    if (r.h_ref < cfg.h_ref_min || r.h_ref > cfg.h_ref_max
        || bc_fabs(r.torso_ref - pi_2) > cfg.th_ref_tol) { st.rx_rejected++; return; }
    have_ref = 1;
    ref_seq = r.seq;
    h_ref = r.h_ref;
    th_ref = r.torso_ref;
    if (r.mode_request == BC_MSG_REQ_RESET) reset_req = 1;  /* main loop, MPC idle */
    else enable = r.mode_request == BC_MSG_REQ_BALANCE;
}

/* Reply sets as bc_fw_can.c: motor 1 opens a set, one valid reply of each closes it. */
static void on_reply(const bc_can_frame_t *f) {
    bc_msg_reply_t r;
    unsigned bit;
    if (bc_msg_unpack_reply(&mc, f, &r) != BC_OK) { st.rx_rejected++; return; }
    bit = 1u << (r.motor - 1);
    if (r.motor == 1) have = 0u;
    else if (!(have & 1u) || (have & bit)) { st.rx_rejected++; return; }
    have |= bit;
    set_q[r.motor - 1] = r.p;
    set_qd[r.motor - 1] = r.v;
    if (have == 7u) {
        have = 0u;
        memcpy(in_q, set_q, sizeof in_q);
        memcpy(in_qd, set_qd, sizeof in_qd);
        set_ready = 1;
    }
}

static void on_frame(const bc_can_frame_t *f) {
    st.rx_frames++;
    if (f->id == BC_MSG_ID_REF) on_ref(f);
    else if (f->id == BC_MSG_ID_REPLY_STOCK
             || (f->id >= BC_MSG_ID_REPLY(1) && f->id <= BC_MSG_ID_REPLY(BC_MSG_N_MOTORS)))
        on_reply(f);
    else st.rx_other++;
}

/* Reads the link until a reply set is complete or the bench closes it (C). */
static void receive_set(void) {
    bc_can_frame_t f;
    char cmd;
    while (!set_ready && !stop) {
        int c = bc_uart_getc(PIL_UART), r;
        if (c < 0) continue;
        r = bc_slcan_feed(&rx, (uint8_t)c, &f, &cmd);
        if (r == BC_SLCAN_FRAME) on_frame(&f);
        else if (r == BC_SLCAN_BAD) st.rx_bad++;
        else if (r == BC_SLCAN_CMD) {
            if (cmd == 'C') stop = 1;
            put_line(cmd == 'O' || cmd == 'C' || cmd == 'S' || cmd == 's' ? "\r" : "\a", 1);
        }
    }
}

static void pack_timing(uint32_t isr, uint32_t mpc, unsigned flags, uint32_t tick,
                        bc_can_frame_t *f) {
    if (isr > 0xFFFFu) isr = 0xFFFFu;
    if (mpc > 0xFFFFFFu) mpc = 0xFFFFFFu;
    f->id = PIL_ID_TIMING;
    f->dlc = 8u;
    f->data[0] = (uint8_t)(isr >> 8); f->data[1] = (uint8_t)isr;
    f->data[2] = (uint8_t)(mpc >> 16); f->data[3] = (uint8_t)(mpc >> 8);
    f->data[4] = (uint8_t)mpc;
    f->data[5] = (uint8_t)flags;
    f->data[6] = (uint8_t)(tick >> 8); f->data[7] = (uint8_t)tick;
}

void SysTick_Handler(void) {
    bc_can_frame_t fr[5];
    unsigned flags = 0u;
    uint32_t isr, mpc;
    int m, n = 1;
    bc_mark_isr_begin();
    (void)BC_SYST_CSR;                      /* read clears COUNTFLAG */
    if (mpc_req != mpc_done) { st.misses++; flags |= PIL_FLAG_MISS; }
    if (set_ready) {
        bc_input_t in;
        in.seq = st.steps;
        in.t_us = st.steps * 1000u;
        memcpy(in.q, in_q, sizeof in.q);
        memcpy(in.qd, in_qd, sizeof in.qd);
        in.h_ref = h_ref;
        in.th_ref = th_ref;
        in.enable = enable;
        set_ready = 0;
        bc_ctrl_fast_step(&ctrl, &in, &out);
        st.steps++;
        if (out.mode == BC_MODE_BALANCE
            && st.steps % (uint32_t)cfg.mpc_period_ticks == 0u) {
            req_tick = fw_ticks;
            mpc_req = mpc_req + 1u;
        }
    } else {
        bc_ctrl_no_input(&ctrl, fw_ticks * 1000u, &out);
        st.no_input++;
        flags |= PIL_FLAG_NO_INPUT;
    }
    {
        bc_msg_status_t s;
        s.mode = (uint8_t)out.mode;
        s.mpc_code = (int8_t)out.mpc_code;
        s.mpc_iters = (uint16_t)(out.mpc_iters < 0 ? 0 : out.mpc_iters);
        s.faults = out.faults;
        s.seq = status_seq++;
        (void)bc_msg_pack_status(&s, &fr[n++]);   /* fr[0] is the timing frame */
    }
    for (m = 1; m <= BC_MSG_N_MOTORS; m++) {
        bc_msg_cmd_t c;
        c.p_des = BC_R(0.0); c.v_des = BC_R(0.0); c.kp = BC_R(0.0); c.kd = BC_R(0.0);
        c.t_ff = out.tau[m - 1];   /* finite and within tau_max: packs */
        (void)bc_msg_pack_cmd(&mc, m, &c, &fr[n++]);
    }
    isr = PIL_TICK_COUNTS - 1u - BC_SYST_CVR;
    if (BC_SYST_CSR & BC_SYST_CSR_COUNTFLAG) { st.overruns++; flags |= PIL_FLAG_OVERRUN; }
    bc_mark_isr_end();
    {
        uint32_t age = have_plan ? fw_ticks - plan_tick : 15u;
        flags |= (age > 15u ? 15u : age) << 4;
    }
    /* Lock-step exchange with the firmware clock stopped (see the top of the file). */
    BC_SYST_CSR = BC_SYST_CSR_CLKSOURCE | BC_SYST_CSR_TICKINT;
    if (isr > st.isr_max) st.isr_max = isr;
    mpc = mpc_last_counts;
    mpc_last_counts = 0u;
    pack_timing(isr, mpc, flags, fw_ticks, &fr[0]);
    fw_ticks = fw_ticks + 1u;
    bc_mark_hold_begin();
    for (m = 0; m < n; m++) send_frame(&fr[m]);
    receive_set();
    bc_mark_hold_end();
    if (!stop) BC_SYST_CSR = BC_SYST_CSR_CLKSOURCE | BC_SYST_CSR_TICKINT | BC_SYST_CSR_ENABLE;
}

static char line[480];

static char *put_str(char *p, const char *s) {
    while (*s) *p++ = *s++;
    return p;
}

static char *put_u(char *p, const char *key, uint32_t v) {
    char tmp[11];
    int k = 0;
    p = put_str(p, ", \"");
    p = put_str(p, key);
    p = put_str(p, "\": ");
    do { tmp[k++] = (char)('0' + v % 10u); v /= 10u; } while (v);
    while (k) *p++ = tmp[--k];
    return p;
}

static void print_summary(void) {
    char *p = line;
    p = put_str(p, "{\"program\": \"bc_pil\", \"board\": \"mps2-an386\", \"precision\": \"");
    p = put_str(p, BC_REAL_IS_FLOAT ? "float" : "double");
    p = put_str(p, "\"");
    p = put_u(p, "clock_hz", PIL_TICK_COUNTS * 1000u);
    p = put_u(p, "tick_counts", PIL_TICK_COUNTS);
    p = put_u(p, "ticks", fw_ticks);
    p = put_u(p, "steps", st.steps);
    p = put_u(p, "no_input", st.no_input);
    p = put_u(p, "mpc_steps", st.mpc_steps);
    p = put_u(p, "deadline_misses", st.misses);
    p = put_u(p, "isr_overruns", st.overruns);
    p = put_u(p, "isr_counts_max", st.isr_max);
    p = put_u(p, "mpc_counts_max", st.mpc_max);
    p = put_u(p, "stack_peak_bytes", bc_board_stack_peak());
    p = put_u(p, "rx_frames", st.rx_frames);
    p = put_u(p, "rx_bad_lines", st.rx_bad);
    p = put_u(p, "rx_other", st.rx_other);
    p = put_u(p, "rx_rejected", st.rx_rejected);
    p = put_u(p, "final_mode", (uint32_t)ctrl.isr.mode);
    p = put_u(p, "final_faults", ctrl.isr.faults);
    p = put_str(p, "}\n");
    *p = '\0';
    bc_semihost_write0(line);
}

int main(void) {
    uint32_t started = 0u;
    bc_ctrl_cfg_default(&cfg);
    bc_msg_cfg_default(&mc);
    if (bc_ctrl_init(&ctrl, &cfg) != BC_OK || bc_msg_cfg_check(&mc) != BC_OK) {
        bc_semihost_write0("bc_pil: configuration rejected\n");
        return 2;
    }
    bc_slcan_rx_init(&rx);
    bc_uart_init(PIL_UART, 16u);
    /* QEMU starts the guest once the bench has connected: put the drivers in motor mode,
     * wait for the first reply set, then start the clock (first tick 1 ms later). */
    send_special(BC_MSG_SPECIAL_ENTER);
    receive_set();
    BC_SYST_RVR = PIL_TICK_COUNTS - 1u;
    BC_SYST_CVR = 0u;
    BC_SYST_CSR = BC_SYST_CSR_CLKSOURCE | BC_SYST_CSR_TICKINT | BC_SYST_CSR_ENABLE;
    for (;;) {
        uint32_t req, tick, t0, d;
        __asm__ volatile("cpsid i" ::: "memory");
        if (stop) break;
        if (reset_req) {               /* bc_ctrl_reset: interrupt masked, MPC idle */
            bc_ctrl_reset(&ctrl);
            reset_req = 0;
        }
        req = mpc_req;
        tick = req_tick;
        if (req == started) {
            __asm__ volatile("wfi" ::: "memory");   /* wakes on the pending SysTick */
            __asm__ volatile("cpsie i" ::: "memory");
            continue;
        }
        __asm__ volatile("cpsie i" ::: "memory");
        started = req;
        t0 = fw_now();
        bc_mark_task_begin();
        bc_ctrl_mpc_step(&ctrl);
        bc_mark_task_end();
        d = fw_now() - t0;
        plan_tick = tick;      /* published inside the step: an interrupt in between sees
                                  an age one tick too old, never too young */
        have_plan = 1;
        mpc_done = req;
        st.mpc_steps++;
        if (d > st.mpc_max) st.mpc_max = d;
        mpc_last_counts = d;
    }
    __asm__ volatile("cpsie i" ::: "memory");
    BC_SYST_CSR = 0u;
    send_special(BC_MSG_SPECIAL_EXIT);
    print_summary();
    return 0;
}
