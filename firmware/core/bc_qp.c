#include "bc_qp.h"
#include "bc_la.h"

/* Step directions for adding row p to the active set A (q rows):
 * with M = L^-1 N_A and w = L^-1 n_p: r = argmin ||M r - w|| (dual step, q) and
 * z = L^-T (w - M r) (primal step, n). M is factored M = Q R by modified Gram-Schmidt,
 * applied twice so Q stays orthogonal in float32 (the normal equations M^T M would
 * square the conditioning). Returns BC_ERR_NOT_PD if N_A is degenerate. */
static int directions(const bc_qp_t *qp, int p, real_t z[BC_QP_NMAX], real_t r[BC_QP_NMAX]) {
    real_t Q[BC_QP_NMAX][BC_QP_NMAX];   /* column j: orthonormal basis of L^-1 N_A */
    real_t R[BC_QP_NMAX][BC_QP_NMAX];   /* upper triangular */
    real_t w[BC_QP_NMAX], col[BC_QP_NMAX], qtw[BC_QP_NMAX];
    int n = qp->n, q = qp->n_active, i, j, k, pass;
    for (i = 0; i < n; i++) w[i] = qp->C[p * n + i];
    bc_la_fwd(qp->L, n, w);
    for (j = 0; j < q; j++) {
        real_t nrm0, nrm = BC_R(0.0);
        for (i = 0; i < n; i++) col[i] = qp->C[qp->active[j] * n + i];
        bc_la_fwd(qp->L, n, col);
        nrm0 = bc_sqrt(bc_la_dot(col, col, n));
        for (k = 0; k < BC_QP_NMAX; k++) R[k][j] = BC_R(0.0);
        for (pass = 0; pass < 2; pass++) {
            for (k = 0; k < j; k++) {
                real_t h = BC_R(0.0);
                for (i = 0; i < n; i++) h += Q[i][k] * col[i];
                for (i = 0; i < n; i++) col[i] -= h * Q[i][k];
                R[k][j] += h;
            }
        }
        nrm = bc_sqrt(bc_la_dot(col, col, n));
        if (!(nrm > BC_R(1e3) * BC_EPS * nrm0)) return BC_ERR_NOT_PD;
        R[j][j] = nrm;
        for (i = 0; i < n; i++) Q[i][j] = col[i] / nrm;
    }
    /* qtw = Q^T w; z direction = w - Q qtw (twice for orthogonality) */
    for (i = 0; i < n; i++) col[i] = w[i];
    for (j = 0; j < q; j++) qtw[j] = BC_R(0.0);
    for (pass = 0; pass < 2; pass++) {
        for (j = 0; j < q; j++) {
            real_t h = BC_R(0.0);
            for (i = 0; i < n; i++) h += Q[i][j] * col[i];
            for (i = 0; i < n; i++) col[i] -= h * Q[i][j];
            qtw[j] += h;
        }
    }
    /* r = R^-1 qtw (back substitution) */
    for (j = q - 1; j >= 0; j--) {
        real_t acc = qtw[j];
        for (k = j + 1; k < q; k++) acc -= R[j][k] * r[k];
        r[j] = acc / R[j][j];
    }
    for (i = 0; i < n; i++) z[i] = col[i];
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
            /* zn = n_p^T z = |w_perp|^2 >= 0; compare with |w|^2 = n_p^T G^-1 n_p, so the
             * test does not depend on the scale of G or of the row. */
            zn = bc_la_dot(z, &qp->C[p * n], n);
            {
                real_t wn[BC_QP_NMAX];
                for (i = 0; i < n; i++) wn[i] = qp->C[p * n + i];
                bc_la_fwd(qp->L, n, wn);
                /* With n rows active, n_p is in their span: only a dual step is
                 * possible, and the active set can never exceed n rows. */
                if (qp->n_active < n && zn > BC_R(1e3) * BC_EPS * bc_la_dot(wn, wn, n))
                    t2 = -(bc_la_dot(&qp->C[p * n], qp->x, n) - qp->d[p]) / zn;
            }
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
