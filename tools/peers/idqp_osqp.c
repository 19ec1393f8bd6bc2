/* OSQP 1.x generated code (matrices as parameters: every ID-QP is a new QP) on the ID-QP:
 * the pattern is dense (upper P: 6 entries, A: PEER_IDQP_M x 3 by columns), so every
 * QP's values fit it; rows past m are 0 >= -inf. Per QP: P, A values (OSQP
 * re-factorises), q, l, u, then a solve from zero (cold, as ours and DAQP: the perturbed
 * QPs are unrelated to each other, and a warm start from the previous one made OSQP
 * declare 197 of the 7000 QPs primal infeasible). -DPEER_OSQP_WS, -DPEER_OSQP_SOLVER as
 * for mpc_osqp.c. */
#include "peer.h"
#include "osqp.h"
#include PEER_OSQP_WS
#include "peer_mpc_const.h"

const char peer_name[] = "osqp";
#define M PEER_IDQP_M
static OSQPFloat Px[6], Ax[3 * M], q[3], l[M], u[M], x0[3], y0[M];

int peer_qp_init(void) { return M <= PEER_QP_MMAX ? 0 : -1; }

int peer_qp_solve(const peer_qp_t *p, preal x[3], int *iters) {
    OSQPSolver *s = &PEER_OSQP_SOLVER;
    int i, j, k = 0;
    if (p->m > M) return -10;  /* more rows than the generated pattern */
    for (j = 0; j < 3; j++)
        for (i = 0; i <= j; i++) Px[k++] = p->G[3 * i + j];
    for (j = 0; j < 3; j++)
        for (i = 0; i < M; i++) Ax[j * M + i] = i < p->m ? p->C[3 * i + j] : 0;
    for (i = 0; i < 3; i++) q[i] = p->g[i];
    for (i = 0; i < M; i++) {
        l[i] = i < p->m ? p->d[i] : -OSQP_INFTY;
        u[i] = OSQP_INFTY;
    }
    if (osqp_update_data_mat(s, Px, OSQP_NULL, 6, Ax, OSQP_NULL, 3 * M) != 0
        || osqp_update_data_vec(s, q, l, u) != 0 || osqp_warm_start(s, x0, y0) != 0)
        return -11;  /* the data did not fit the generated workspace */
    osqp_solve(s);
    x[0] = s->solution->x[0]; x[1] = s->solution->x[1]; x[2] = s->solution->x[2];
    *iters = (int)s->info->iter;
    return s->info->status_val == OSQP_SOLVED ? 0 : (int)s->info->status_val;
}
