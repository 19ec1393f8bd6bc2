/* Registry of test tables (one per module). Each test_<module>.c defines
 * `const bc_test_case_t bc_tests_<module>[]` and `const int bc_tests_<module>_count`. */
#ifndef BC_TEST_LIST_H
#define BC_TEST_LIST_H
#include "bc_test.h"

#define BC_TEST_TABLES(X) X(types) X(la) X(mpc) X(qp) X(ctrl) X(msg)

#define BC_DECL_(m) extern const bc_test_case_t bc_tests_##m[]; extern const int bc_tests_##m##_count;
BC_TEST_TABLES(BC_DECL_)
typedef struct { const char *name; const bc_test_case_t *cases; const int *count; } bc_test_table_t;
#define BC_ROW_(m) { #m, bc_tests_##m, &bc_tests_##m##_count },
static const bc_test_table_t bc_test_tables[] = { BC_TEST_TABLES(BC_ROW_) };
static const int bc_test_n_tables = (int)(sizeof bc_test_tables / sizeof bc_test_tables[0]);
#endif
