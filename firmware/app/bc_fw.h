/* Firmware host build (build/host/bc_fw): the controller core plus the Linux HAL, talking
 * LCM or SocketCAN to the bench (SPEC sections 6-8). This header is shared by the main
 * program (bc_fw.c) and the two transports (bc_fw_lcm.c, bc_fw_can.c).
 *
 * Receive path, both transports: every message or frame is validated before it can reach
 * the core; a rejected one is counted by reason and changes no state (SPEC 7). Valid joint
 * samples then go through one sequence filter (duplicates and older samples are dropped,
 * never acted on), and only then into bc_ctrl_step.
 *
 * Modes: lock-step (one bc_ctrl_step and one command per accepted sample, no clocks, so a
 * run is deterministic) and real-time (1 kHz loop on absolute CLOCK_MONOTONIC deadlines;
 * the newest sample since the last tick is used, a tick without one is bc_ctrl_no_input,
 * so the core's watchdog sees lost input). */
#ifndef BC_FW_H
#define BC_FW_H
#include <stdint.h>
#include "bc_ctrl.h"
#include "bc_msg.h"

enum { BC_FW_LCM = 0, BC_FW_CAN = 1 };

#define BC_FW_HIST_N 20000   /* tick-duration histogram: 1 us bins up to 20 ms */

typedef struct {
    int transport;           /* BC_FW_LCM or BC_FW_CAN */
    int realtime;            /* 0 lock-step, 1 real-time */
    const char *lcm_url;
    const char *chan_prefix; /* LCM channels <prefix>STATE, CMD, REF, STATUS */
    const char *can_if;
    int status_div;          /* status every N ticks; lock-step default 1, real-time 10 */
    int solver, horizon, mpc_period, mpc_iters;
    double run_s;            /* stop after this long (s); 0: until SIGINT/SIGTERM */
    double idle_exit_s;      /* stop after this long without input (s); 0: never */
    int rt_priority;         /* real-time: SCHED_FIFO priority (1..99); 0: normal */
} bc_fw_opts_t;

/* Rejections and events since start. The LCM status message carries the first five
 * (n_truncated includes over-long messages; CAN frame errors are reported in the JSON). */
typedef struct {
    uint32_t bad_fingerprint;  /* LCM: wrong type hash */
    uint32_t truncated;        /* LCM: shorter than the type's size (or undecodable) */
    uint32_t oversize;         /* LCM: longer than the type's fixed size */
    uint32_t out_of_range;     /* NaN/Inf or beyond the core's accepted ranges */
    uint32_t stale;            /* seq (or utime for references) older than the last */
    uint32_t duplicate;        /* seq equal to the last accepted one */
    uint32_t can_bad_dlc;      /* CAN: wrong data length for the ID */
    uint32_t can_special;      /* CAN: a special frame (FF..FC/FD/FE) seen on our bus */
    uint32_t can_bad_id;       /* CAN: reply byte 0 does not match the ID */
    uint32_t can_foreign_cmd;  /* CAN: a command frame from another master */
    uint32_t can_incomplete;   /* CAN: reply sets abandoned before all three motors */
    uint32_t rx_state;         /* accepted joint samples (LCM) or reply sets (CAN) */
    uint32_t rx_ref;           /* accepted references */
    uint32_t superseded;       /* real-time: valid samples replaced by a newer one */
    uint32_t steps;            /* bc_ctrl_step calls */
    uint32_t no_input;         /* real-time: ticks with no new sample */
    uint32_t ticks;            /* real-time loop ticks */
    uint32_t deadline_miss;    /* real-time: ticks whose work ended after the next deadline */
    uint32_t tx_cmd, tx_status, tx_fail;
} bc_fw_counts_t;

/* A sample more than this far ahead of the last accepted one is not believed (a corrupted
 * seq or time stamp would otherwise lock out every later, genuine sample): counted as out
 * of range and ignored. 1000 samples / 1 s is far beyond any real gap at 1 kHz (the
 * core's watchdog, 20 ms, has long latched by then). */
#define BC_FW_SEQ_WINDOW 1000
#define BC_FW_UTIME_WINDOW_US 1000000

typedef struct {
    int have;
    int64_t last;            /* seq of the last accepted sample */
    int64_t last_utime;      /* its time stamp (us) */
} bc_fw_seq_t;

typedef struct {
    bc_fw_opts_t opt;
    bc_ctrl_cfg_t cfg;
    bc_ctrl_t ctrl;
    bc_output_t out;           /* output of the latest tick */
    real_t h_ref, th_ref;      /* latest accepted reference (m, rad) */
    int enable;                /* BALANCE requested by the reference */
    bc_fw_seq_t seq;           /* joint-sample sequence filter */
    bc_fw_counts_t n;
    uint32_t hist[BC_FW_HIST_N + 1];  /* tick durations, 1 us bins, last = overflow */
    uint32_t late_hist[BC_FW_HIST_N + 1]; /* real-time: wake-up lateness, 1 us bins */
    double late_us_max;        /* real-time: latest wake-up after its deadline (us) */
    int rt_status;             /* bc_hal_rt_setup result; 1: not asked */
    double tick_us;            /* duration of the latest tick (us) */
    double tick_us_max;
    uint64_t t_start_us, t_last_rx_us;
    uint32_t last_step_t_us;   /* time stamp of the latest stepped sample (us) */
    uint32_t idle_ticks;       /* ticks run since then without a sample */
} bc_fw_t;

/* 0 accept, 1 duplicate, 2 stale (older seq or time stamp not advancing), 3 too far
 * ahead (seq or time stamp beyond the windows above). Does not update the filter. */
int bc_fw_seq_check(const bc_fw_seq_t *s, int64_t seq, int64_t utime);
void bc_fw_seq_accept(bc_fw_seq_t *s, int64_t seq, int64_t utime);
/* 1 when q, qd are finite and within the core's configured ranges. */
int bc_fw_state_ok(const bc_fw_t *fw, const double q[3], const double qd[3]);
/* Applies a reference (mode_request BC_MSG_REQ_*); 0 accepted, -1 out of range. */
int bc_fw_set_ref(bc_fw_t *fw, double h_ref, double th_ref, int mode_request);
/* One control tick on an accepted sample / without one; timed into the histogram.
 * Without one, the core's watchdog time is the latest sample's time stamp plus the ticks
 * run since (as an MCU's timer ISR counts): a pause of the whole process is a deadline
 * miss, not lost input, while input that stops as bc_fw runs trips it on time. */
void bc_fw_step(bc_fw_t *fw, uint32_t seq, uint32_t t_us, const double q[3],
                const double qd[3]);
void bc_fw_no_input(bc_fw_t *fw);
/* Real-time loops: the wake-up at `now_us` for the deadline `deadline_us`, into late_hist. */
void bc_fw_note_wake(bc_fw_t *fw, uint64_t deadline_us, uint64_t now_us);
/* 1 when the run should end (signal, --run-s, --idle-exit-s). */
int bc_fw_should_stop(const bc_fw_t *fw);

int bc_fw_run_lcm(bc_fw_t *fw);
int bc_fw_run_can(bc_fw_t *fw);
#endif
