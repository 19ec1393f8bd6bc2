#include "bc_test.h"
#include "bc_la.h"

/* A = L L^T with a known L; the factor must come back, and solves must invert. */
static void test_chol_known(void) {
    const real_t l_ref[9] = { 2, 0, 0,  BC_R(-1.0), 3, 0,  BC_R(0.5), BC_R(1.5), 1 };
    real_t a[9], b[3], x[3] = { BC_R(1.0), BC_R(-2.0), BC_R(0.25) };
    int i, j, k;
    for (i = 0; i < 3; i++)
        for (j = 0; j < 3; j++) {
            real_t s = 0;
            for (k = 0; k < 3; k++) s += l_ref[i * 3 + k] * l_ref[j * 3 + k];
            a[i * 3 + j] = s;
        }
    for (i = 0; i < 3; i++) {
        b[i] = 0;
        for (j = 0; j < 3; j++) b[i] += a[i * 3 + j] * x[j];
    }
    BC_CHECK(bc_la_chol(a, 3) == BC_OK);
    for (i = 0; i < 3; i++)
        for (j = 0; j <= i; j++) BC_CHECK_NEAR(a[i * 3 + j], l_ref[i * 3 + j], 1e-5);
    bc_la_chol_solve(a, 3, b);
    for (i = 0; i < 3; i++) BC_CHECK_NEAR(b[i], x[i], 1e-5);
}

static void test_chol_not_pd(void) {
    real_t a[4] = { 1, 2, 2, 1 };  /* eigenvalues 3, -1 */
    real_t z[4] = { 0, 0, 0, 0 };
    BC_CHECK(bc_la_chol(a, 2) == BC_ERR_NOT_PD);
    BC_CHECK(bc_la_chol(z, 2) == BC_ERR_NOT_PD);
}

static void test_triangular(void) {
    const real_t l[4] = { 2, 0, 1, 4 };
    real_t b[2] = { 4, 10 };
    bc_la_fwd(l, 2, b);            /* y = [2, 2] */
    BC_CHECK_NEAR(b[0], 2.0, 1e-6);
    BC_CHECK_NEAR(b[1], 2.0, 1e-6);
    bc_la_bwd(l, 2, b);            /* L^T x = y: x1 = 0.5, x0 = (2 - 0.5)/2 */
    BC_CHECK_NEAR(b[1], 0.5, 1e-6);
    BC_CHECK_NEAR(b[0], 0.75, 1e-6);
}

const bc_test_case_t bc_tests_la[] = {
    {"chol_known", test_chol_known}, {"chol_not_pd", test_chol_not_pd},
    {"triangular", test_triangular} };
const int bc_tests_la_count = 3;
