/* DAQP (dual active set, C from its source distribution) on the ID-QP: set up once for
 * n = 3 and PEER_QP_MMAX general rows (its workspace is allocated there, on the heap);
 * per QP the data are copied, the LDP is re-formed (daqp_update_ldp) and solved from an
 * empty working set, as the core starts (cold). Unused rows are 0 >= -inf. */
#include <string.h>
#include "peer.h"
#include "api.h"
#include "utils.h"

const char peer_name[] = "daqp";
static c_float H[9], f[3], A[PEER_QP_MMAX * 3], bu[PEER_QP_MMAX], bl[PEER_QP_MMAX];
static c_float xs[3], lam[PEER_QP_MMAX];
static int sense[PEER_QP_MMAX];
static DAQPProblem prob;
static DAQPWorkspace work;

int peer_qp_init(void) {
    int i;
    for (i = 0; i < 9; i++) H[i] = (c_float)(i % 4 == 0);
    for (i = 0; i < PEER_QP_MMAX; i++) { bu[i] = DAQP_INF; bl[i] = -DAQP_INF; }
    memset(&prob, 0, sizeof prob);
    prob.n = 3; prob.m = PEER_QP_MMAX; prob.ms = 0;
    prob.H = H; prob.f = f; prob.A = A; prob.bupper = bu; prob.blower = bl;
    prob.sense = sense;
    memset(&work, 0, sizeof work);
    return setup_daqp(&prob, &work, NULL) < 0 ? -1 : 0;
}

int peer_qp_solve(const peer_qp_t *q, preal x[3], int *iters) {
    DAQPResult res;
    int i;
    for (i = 0; i < 9; i++) H[i] = q->G[i];
    for (i = 0; i < 3; i++) f[i] = q->g[i];
    for (i = 0; i < PEER_QP_MMAX; i++) {
        int in = i < q->m;
        A[3 * i] = in ? q->C[3 * i] : 0;
        A[3 * i + 1] = in ? q->C[3 * i + 1] : 0;
        A[3 * i + 2] = in ? q->C[3 * i + 2] : 0;
        bl[i] = in ? q->d[i] : -DAQP_INF;
        sense[i] = 0;
    }
    res.x = xs; res.lam = lam;
    res.exitflag = daqp_update_ldp(DAQP_UPDATE_Rinv | DAQP_UPDATE_M | DAQP_UPDATE_v
                                   | DAQP_UPDATE_d | DAQP_UPDATE_sense, &work, &prob);
    if (res.exitflag >= 0) daqp_solve(&res, &work);
    x[0] = xs[0]; x[1] = xs[1]; x[2] = xs[2];
    *iters = work.iterations;
    return res.exitflag > 0 ? 0 : res.exitflag;
}
