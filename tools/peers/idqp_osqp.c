/* OSQP 1.x generated code (matrices as parameters: every ID-QP is a new QP) on the ID-QP:
 * the pattern is dense (upper P: 6 entries, A: PEER_OSQP_M x 3 by columns), so every
 * QP's values fit it; rows past m are 0 >= -inf. Per QP: P, A values (OSQP
 * re-factorises), q, l, u, then solve, warm-started from the previous QP's solution
 * (its default). -DPEER_OSQP_WS, -DPEER_OSQP_SOLVER as for mpc_osqp.c. */
#include "peer.h"
#include "osqp.h"
#include PEER_OSQP_WS

const char peer_name[] = "osqp";
#define M PEER_OSQP_M
static OSQPFloat Px[6], Ax[3 * M], q[3], l[M], u[M];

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
    osqp_update_data_mat(s, Px, OSQP_NULL, 6, Ax, OSQP_NULL, 3 * M);
    osqp_update_data_vec(s, q, l, u);
    osqp_solve(s);
    x[0] = s->solution->x[0]; x[1] = s->solution->x[1]; x[2] = s->solution->x[2];
    *iters = (int)s->info->iter;
    return s->info->status_val == OSQP_SOLVED ? 0 : (int)s->info->status_val;
}
