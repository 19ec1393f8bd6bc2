/* Region markers for instruction counting on emulated cores (tools/qemu_plugin). With
 * BC_WCET_MARKS defined they are calls of empty noipa functions that the board layer
 * defines; otherwise they compile to nothing. */
#ifndef BC_MARKS_H
#define BC_MARKS_H
#ifdef BC_WCET_MARKS
void bc_mark_tick_begin(void);
void bc_mark_tick_end(void);
void bc_mark_mpc_begin(void);
void bc_mark_mpc_end(void);
void bc_mark_idqp_begin(void);
void bc_mark_idqp_end(void);
void bc_mark_est_begin(void);
void bc_mark_est_end(void);
#define BC_MARK(x) bc_mark_##x()
#else
#define BC_MARK(x) ((void)0)
#endif
#endif
