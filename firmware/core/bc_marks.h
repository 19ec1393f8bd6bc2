/* Region markers for instruction counting on emulated cores (tools/qemu_plugin): empty
 * noipa functions whose entry the plugin finds by symbol name. Region r spans from the
 * first instruction of bc_mark_<r>_begin to the first instruction of bc_mark_<r>_end.
 * The board layer defines them (firmware/hal/cortexm/bc_marks.c). The core calls them
 * only with BC_WCET_MARKS defined; otherwise BC_MARK compiles to nothing. */
#ifndef BC_MARKS_H
#define BC_MARKS_H
void bc_mark_tick_begin(void);
void bc_mark_tick_end(void);
void bc_mark_mpc_begin(void);
void bc_mark_mpc_end(void);
void bc_mark_idqp_begin(void);
void bc_mark_idqp_end(void);
void bc_mark_est_begin(void);
void bc_mark_est_end(void);
#ifdef BC_WCET_MARKS
#define BC_MARK(x) bc_mark_##x()
#else
#define BC_MARK(x) ((void)0)
#endif
#endif
