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
const bc_test_case_t bc_tests_types[] = { {"isfinite", test_isfinite}, {"err_str", test_err_str} };
const int bc_tests_types_count = 2;
