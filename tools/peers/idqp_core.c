/* Our ID-QP solver (firmware/core/bc_qp.c, Goldfarb-Idnani dual active set) behind the
 * peer interface, cold on every QP, with the firmware's cap and tolerance. */
#include <string.h>
#include "peer.h"
#include "bc_idqp.h"

const char peer_name[] = "core";
static bc_qp_t qp;
static int g_max_iter;

int peer_qp_init(void) {
    bc_idqp_cfg_t c;
    bc_idqp_cfg_default(&c);
    g_max_iter = c.max_iter;
    return 0;
}

int peer_qp_solve(const peer_qp_t *q, preal x[3], int *iters) {
    const real_t tol = BC_REAL_IS_FLOAT ? BC_R(1e-5) : BC_R(1e-9);  /* as bc_idqp.c */
    int err;
    qp.n = q->n; qp.m = q->m;
    memcpy(qp.G, q->G, sizeof q->G);
    memcpy(qp.g, q->g, sizeof q->g);
    memcpy(qp.C, q->C, (size_t)(3 * q->m) * sizeof q->C[0]);
    memcpy(qp.d, q->d, (size_t)q->m * sizeof q->d[0]);
    err = bc_qp_solve(&qp, g_max_iter, tol);
    x[0] = qp.x[0]; x[1] = qp.x[1]; x[2] = qp.x[2];
    *iters = qp.iters;
    return err;
}
