/* Linux HAL of the firmware host build (build/host/bc_fw): monotonic time, absolute-deadline
 * sleeps, signals and SocketCAN. LCM needs no wrapper: liblcm is used as is (bc_fw_lcm.c).
 * Only firmware/app/ includes this; the core sees no OS header. */
#ifndef BC_HAL_H
#define BC_HAL_H
#include <stdint.h>
#include "bc_msg.h"

/* CLOCK_MONOTONIC in microseconds. */
uint64_t bc_hal_now_us(void);
/* Sleeps until the absolute CLOCK_MONOTONIC time t_us (clock_nanosleep TIMER_ABSTIME);
 * returns early (nonzero) if a signal arrived. */
int bc_hal_sleep_until_us(uint64_t t_us);
/* Advances an absolute deadline *next by one period after the work of a tick; if the
 * work ended past the new deadline, skips the lost ticks (keeping the phase) and
 * returns 1 (a deadline miss), else 0. */
int bc_hal_next_deadline(uint64_t *next, uint64_t period_us);

/* Real-time scheduling for the 1 kHz loop: SCHED_FIFO at `prio` (1..99) and all memory
 * locked (no page faults in the loop). 0 done, < 0 errno (e.g. -EPERM without
 * CAP_SYS_NICE); the process then keeps its normal scheduling. */
int bc_hal_rt_setup(int prio);

/* SIGINT/SIGTERM set a flag instead of killing the process; SIGPIPE is ignored. */
void bc_hal_signals_install(void);
int bc_hal_stop_requested(void);

/* Waits up to timeout_us (< 0: forever, 0: poll) for fd to become readable.
 * 1 readable, 0 timeout or interrupted by a signal, < 0 error. */
int bc_hal_wait_readable(int fd, int64_t timeout_us);

/* SocketCAN raw socket on interface `ifname`, non-blocking, receiving only the IDs in
 * ids[0..n_ids) (exact 11-bit matches). Returns the fd or < 0 (errno style, message on
 * stderr). */
int bc_hal_can_open(const char *ifname, const uint32_t *ids, int n_ids);
/* 0 sent, < 0 error (-EAGAIN when the queue is full). */
int bc_hal_can_send(int fd, const bc_can_frame_t *f);
/* 1 got a frame, 0 none pending, < 0 error. Error/RTR/extended frames are skipped. */
int bc_hal_can_recv(int fd, bc_can_frame_t *f);
void bc_hal_can_close(int fd);
#endif
