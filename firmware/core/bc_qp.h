/* Small dense strictly convex QP, Goldfarb-Idnani dual active-set method:
 *   minimise 1/2 x^T G x + g^T x   subject to   C x >= d   (m rows).
 * G must be SPD. Sizes are bounded by BC_QP_NMAX and BC_QP_MMAX; all memory is in the
 * caller's bc_qp_t. The iteration count is capped (max_iter), so the solve time is
 * bounded. */
#ifndef BC_QP_H
#define BC_QP_H
#include "bc_types.h"

#define BC_QP_NMAX 3
#define BC_QP_MMAX 20

typedef struct {
    int n, m;                          /* sizes of this problem */
    real_t G[BC_QP_NMAX * BC_QP_NMAX]; /* (n x n) Hessian, row-major */
    real_t g[BC_QP_NMAX];              /* (n) linear term */
    real_t C[BC_QP_MMAX * BC_QP_NMAX]; /* (m x n) constraint rows */
    real_t d[BC_QP_MMAX];              /* (m) bounds */
    /* results */
    real_t x[BC_QP_NMAX];              /* (n) solution */
    real_t lam[BC_QP_MMAX];            /* (m) multipliers, >= 0, zero when inactive */
    int active[BC_QP_NMAX];            /* indices of the active rows */
    int n_active;
    int iters;                         /* outer iterations (constraints added) */
    /* scratch */
    real_t L[BC_QP_NMAX * BC_QP_NMAX]; /* Cholesky factor of G */
} bc_qp_t;

/* Solve; returns BC_OK, BC_ERR_NOT_PD (G), BC_ERR_INFEASIBLE or BC_ERR_MAXITER. On
 * error x holds the last (dual-feasible) iterate, which satisfies the active rows. */
int bc_qp_solve(bc_qp_t *qp, int max_iter, real_t tol);
#endif
