#include "bc_la.h"

int bc_la_chol(real_t *a, int n) {
    int i, j, k;
    for (j = 0; j < n; j++) {
        real_t d = a[j * n + j];
        real_t scale = bc_fabs(d);
        for (k = 0; k < j; k++) d -= a[j * n + k] * a[j * n + k];
        /* Relative pivot test: a pivot lost to round-off means "not PD" in practice. */
        if (!(d > scale * BC_R(64.0) * BC_EPS) || !bc_isfinite(d)) return BC_ERR_NOT_PD;
        d = bc_sqrt(d);
        a[j * n + j] = d;
        for (i = j + 1; i < n; i++) {
            real_t s = a[i * n + j];
            for (k = 0; k < j; k++) s -= a[i * n + k] * a[j * n + k];
            a[i * n + j] = s / d;
        }
    }
    return BC_OK;
}

void bc_la_fwd(const real_t *l, int n, real_t *b) {
    int i, k;
    for (i = 0; i < n; i++) {
        real_t s = b[i];
        for (k = 0; k < i; k++) s -= l[i * n + k] * b[k];
        b[i] = s / l[i * n + i];
    }
}

void bc_la_bwd(const real_t *l, int n, real_t *b) {
    int i, k;
    for (i = n - 1; i >= 0; i--) {
        real_t s = b[i];
        for (k = i + 1; k < n; k++) s -= l[k * n + i] * b[k];
        b[i] = s / l[i * n + i];
    }
}

void bc_la_chol_solve(const real_t *l, int n, real_t *b) {
    bc_la_fwd(l, n, b);
    bc_la_bwd(l, n, b);
}

real_t bc_la_dot(const real_t *a, const real_t *b, int n) {
    real_t s = BC_R(0.0);
    int i;
    for (i = 0; i < n; i++) s += a[i] * b[i];
    return s;
}
