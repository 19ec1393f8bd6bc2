/* Empty backends: the baseline image whose .text and RAM are subtracted from each
 * solver's image, so that the figures are the solver's own. */
#include "peer.h"

const char peer_name[] = "null";
#ifdef PEER_P
int peer_mpc_init(int mode) { return mode < 0; }
void peer_mpc_reset(void) {}
int peer_mpc_solve(const peer_tick_t *t, preal *V, int *iters) {
    int k;
    for (k = 0; k < PEER_NV; k++) V[k] = t->s0[0];
    *iters = 0;
    return 0;
}
#else
int peer_qp_init(void) { return 0; }
int peer_qp_solve(const peer_qp_t *q, preal x[3], int *iters) {
    x[0] = q->g[0]; x[1] = q->g[1]; x[2] = q->g[2];
    *iters = 0;
    return 0;
}
#endif
