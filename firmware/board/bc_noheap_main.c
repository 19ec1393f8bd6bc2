/* Main of the no-heap proof image (make check-noheap). The image is linked with every
 * newlib allocator symbol wrapped and no wrapper defined, and with the whole core
 * archive, so any reference to an allocator anywhere in the core or in the libc/libm
 * code it pulls in is a link error. No stdio here: newlib's printf allocates. */
#include "bc_types.h"
#include "bc_board.h"
#include "bc_semihost.h"

int main(void) {
    volatile int err = BC_ERR_ARG;
    const char *s = bc_err_str(err);
    /* TODO(lead's API): call bc_ctrl_init / bc_ctrl_step here once they exist. */
    bc_semihost_write0("noheap image: stack peak ");
    bc_semihost_write_dec(bc_board_stack_peak());
    bc_semihost_write0(" bytes\n");
    return s[0] == '\0';
}
