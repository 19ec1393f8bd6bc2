#include "bc_test.h"
#include "bc_types.h"

static void test_isfinite(void) {
    volatile real_t zero = BC_R(0.0);
    BC_CHECK(bc_isfinite(BC_R(1.0)));
    BC_CHECK(!bc_isfinite(BC_R(1.0) / zero));
    BC_CHECK(!bc_isfinite(zero / zero));
    BC_CHECK(bc_clamp(BC_R(3.0), BC_R(-1.0), BC_R(2.0)) == BC_R(2.0));
}
static void test_err_str(void) {
    BC_CHECK(bc_err_str(BC_ERR_NOT_PD)[0] == 'm');
    BC_CHECK(bc_err_str(-99)[0] == 'u');
}
/* The barrier's log: a few ulp of libm's over the whole range it sees. */
static void test_log_fast(void) {
    double x, worst = 0.0;
    for (x = 1e-12; x < 1e6; x *= 1.01) {
        double ref = log((double)(real_t)x), got = (double)bc_log_fast((real_t)x);
        double err = fabs(got - ref) / (fabs(ref) > 1.0 ? fabs(ref) : 1.0);
        if (err > worst) worst = err;
    }
    BC_CHECK(worst < 8.0 * (double)BC_EPS);
    BC_CHECK(bc_log_fast(BC_R(1.0)) == BC_R(0.0));
    BC_CHECK(bc_isfinite(bc_log_fast(BC_R(0.0))) && bc_log_fast(BC_R(0.0)) < BC_R(-60.0));
}
const bc_test_case_t bc_tests_types[] = { {"isfinite", test_isfinite}, {"err_str", test_err_str},
                                          {"log_fast", test_log_fast} };
const int bc_tests_types_count = 3;
