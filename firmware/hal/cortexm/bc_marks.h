/* WCET region markers: empty functions whose entry the QEMU instruction-count plugin
 * (tools/qemu_plugin/insn_count.c) finds by symbol name. Region r spans from the first
 * instruction of bc_mark_<r>_begin to the first instruction of bc_mark_<r>_end.
 * The core calls them through firmware/core/bc_marks.h only when BC_WCET_MARKS is
 * defined; these are the definitions for Cortex-M images. */
#ifndef BC_HAL_MARKS_H
#define BC_HAL_MARKS_H
void bc_mark_tick_begin(void);
void bc_mark_tick_end(void);
void bc_mark_mpc_begin(void);
void bc_mark_mpc_end(void);
void bc_mark_idqp_begin(void);
void bc_mark_idqp_end(void);
void bc_mark_est_begin(void);
void bc_mark_est_end(void);
#endif
