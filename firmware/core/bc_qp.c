#include "bc_qp.h"
#include "bc_la.h"

/* Step directions for adding row p to the active set A (q rows):
 * with M = L^-1 N_A and w = L^-1 n_p: r = (M^T M)^-1 M^T w (dual step, q) and
 * z = L^-T (w - M r) (primal step, n). Returns BC_ERR_NOT_PD if N_A is degenerate. */
static int directions(const bc_qp_t *qp, int p, real_t z[BC_QP_NMAX], real_t r[BC_QP_NMAX]) {
    real_t M[BC_QP_NMAX][BC_QP_NMAX];   /* column j = L^-1 n_{A_j} */
    real_t S[BC_QP_NMAX * BC_QP_NMAX], w[BC_QP_NMAX], col[BC_QP_NMAX];
    int n = qp->n, q = qp->n_active, i, j, k;
    for (i = 0; i < n; i++) w[i] = qp->C[p * n + i];
    bc_la_fwd(qp->L, n, w);
    for (j = 0; j < q; j++) {
        for (i = 0; i < n; i++) col[i] = qp->C[qp->active[j] * n + i];
        bc_la_fwd(qp->L, n, col);
        for (i = 0; i < n; i++) M[i][j] = col[i];
    }
    for (j = 0; j < q; j++) {
        for (k = 0; k < q; k++) {
            real_t s = BC_R(0.0);
            for (i = 0; i < n; i++) s += M[i][j] * M[i][k];
            S[j * q + k] = s;
        }
        r[j] = BC_R(0.0);
        for (i = 0; i < n; i++) r[j] += M[i][j] * w[i];
    }
    if (q > 0) {
        if (bc_la_chol(S, q) != BC_OK) return BC_ERR_NOT_PD;
        bc_la_chol_solve(S, q, r);
    }
    for (i = 0; i < n; i++) {
        real_t s = w[i];
        for (j = 0; j < q; j++) s -= M[i][j] * r[j];
        z[i] = s;
    }
    bc_la_bwd(qp->L, n, z);
    return BC_OK;
}

static void drop(bc_qp_t *qp, int j) {
    int k;
    for (k = j; k + 1 < qp->n_active; k++) qp->active[k] = qp->active[k + 1];
    qp->n_active--;
}

int bc_qp_solve(bc_qp_t *qp, int max_iter, real_t tol) {
    int n = qp->n, m = qp->m, i, j, it;
    real_t u[BC_QP_NMAX + 1];  /* multipliers of the active rows, then of p */
    if (n < 1 || n > BC_QP_NMAX || m < 0 || m > BC_QP_MMAX) return BC_ERR_ARG;
    for (i = 0; i < n * n; i++) qp->L[i] = qp->G[i];
    for (i = 0; i < m; i++) qp->lam[i] = BC_R(0.0);
    qp->n_active = 0;
    qp->iters = 0;
    if (bc_la_chol(qp->L, n) != BC_OK) return BC_ERR_NOT_PD;
    /* Unconstrained minimum x = -G^-1 g. */
    for (i = 0; i < n; i++) qp->x[i] = -qp->g[i];
    bc_la_chol_solve(qp->L, n, qp->x);

    for (it = 0; it < max_iter; it++) {
        int p = -1, drops;
        real_t worst = BC_R(0.0), up = BC_R(0.0);
        for (i = 0; i < m; i++) {
            int is_active = 0;
            real_t s;
            for (j = 0; j < qp->n_active; j++) is_active |= qp->active[j] == i;
            if (is_active) continue;
            s = bc_la_dot(&qp->C[i * n], qp->x, n) - qp->d[i];
            if (s < -tol * (BC_R(1.0) + bc_fabs(qp->d[i])) && s < worst) { worst = s; p = i; }
        }
        if (p < 0) break;  /* primal feasible and dual feasible: optimal */
        qp->iters++;
        for (j = 0; j < qp->n_active; j++) u[j] = qp->lam[qp->active[j]];
        /* Add p: partial steps drop blocking rows, at most n of them. */
        for (drops = 0; drops <= BC_QP_NMAX; drops++) {
            real_t z[BC_QP_NMAX], r[BC_QP_NMAX], t1 = BC_REAL_MAX, t2 = BC_REAL_MAX, t, zn;
            int l = -1;
            if (directions(qp, p, z, r) != BC_OK) return BC_ERR_INFEASIBLE;
            for (j = 0; j < qp->n_active; j++)
                if (r[j] > BC_R(0.0) && u[j] / r[j] < t1) { t1 = u[j] / r[j]; l = j; }
            zn = bc_la_dot(z, &qp->C[p * n], n);
            if (zn > BC_EPS * BC_R(1e3) * (BC_R(1.0) + bc_la_dot(&qp->C[p * n], &qp->C[p * n], n)))
                t2 = -(bc_la_dot(&qp->C[p * n], qp->x, n) - qp->d[p]) / zn;
            if (t1 >= BC_REAL_MAX && t2 >= BC_REAL_MAX) return BC_ERR_INFEASIBLE;
            t = bc_min(t1, t2);
            if (t2 < BC_REAL_MAX)
                for (i = 0; i < n; i++) qp->x[i] += t * z[i];
            for (j = 0; j < qp->n_active; j++) u[j] -= t * r[j];
            up += t;
            if (t2 <= t1) {
                qp->active[qp->n_active] = p;
                u[qp->n_active] = up;
                qp->n_active++;
                break;
            }
            /* Blocking row l leaves the active set. */
            qp->lam[qp->active[l]] = BC_R(0.0);
            for (j = l; j + 1 < qp->n_active; j++) u[j] = u[j + 1];
            drop(qp, l);
        }
        if (drops > BC_QP_NMAX) return BC_ERR_MAXITER;
        for (j = 0; j < qp->n_active; j++) qp->lam[qp->active[j]] = u[j];
        if (it + 1 == max_iter) {
            /* Cap reached: optimal only if nothing is violated any more. */
            for (i = 0; i < m; i++)
                if (bc_la_dot(&qp->C[i * n], qp->x, n) - qp->d[i] < -tol * (BC_R(1.0) + bc_fabs(qp->d[i])))
                    return BC_ERR_MAXITER;
        }
    }
    return BC_OK;
}
