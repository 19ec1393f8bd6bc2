/* Tiny dense linear algebra on row-major arrays. Sizes are run-time values, bounded by
 * the caller's storage; nothing here allocates. */
#ifndef BC_LA_H
#define BC_LA_H
#include "bc_types.h"

/* In-place Cholesky A = L L^T of an n x n SPD matrix (row-major, lda = n); L overwrites
 * the lower triangle, the strict upper triangle is left untouched. Returns BC_OK or
 * BC_ERR_NOT_PD if a pivot is <= tiny (relative to the diagonal). */
int bc_la_chol(real_t *a, int n);
/* Solve L y = b (forward) then L^T x = y (backward), in place on b (n). */
void bc_la_chol_solve(const real_t *l, int n, real_t *b);
/* Forward substitution L y = b, in place. */
void bc_la_fwd(const real_t *l, int n, real_t *b);
/* Backward substitution L^T x = y, in place. */
void bc_la_bwd(const real_t *l, int n, real_t *b);
real_t bc_la_dot(const real_t *a, const real_t *b, int n);
#endif
