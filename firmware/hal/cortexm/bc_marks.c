/* Marker definitions. noipa keeps every call and keeps the eight identical empty bodies
 * from being folded into one address (the plugin tells regions apart by address). */
#include "bc_marks.h"

#define BC_MARK_FN(name) __attribute__((noipa)) void name(void) { __asm__ volatile(""); }
BC_MARK_FN(bc_mark_tick_begin)
BC_MARK_FN(bc_mark_tick_end)
BC_MARK_FN(bc_mark_mpc_begin)
BC_MARK_FN(bc_mark_mpc_end)
BC_MARK_FN(bc_mark_idqp_begin)
BC_MARK_FN(bc_mark_idqp_end)
BC_MARK_FN(bc_mark_est_begin)
BC_MARK_FN(bc_mark_est_end)
