/* Runs every registered test table; returns the number of failures (0 = pass), so the
 * exit status reaches make on the host and, through semihosting, on QEMU. */
#include "bc_test.h"
#include "test_list.h"

int bc_test_failures = 0;
int bc_test_checks = 0;

int main(void) {
    int t, i;
    for (t = 0; t < bc_test_n_tables; t++) {
        for (i = 0; i < *bc_test_tables[t].count; i++) {
            int before = bc_test_failures;
            bc_test_tables[t].cases[i].fn();
            printf("%s %s.%s\n", bc_test_failures == before ? "ok  " : "FAIL",
                   bc_test_tables[t].name, bc_test_tables[t].cases[i].name);
        }
    }
    printf("%d checks, %d failures\n", bc_test_checks, bc_test_failures);
    return bc_test_failures == 0 ? 0 : 1;
}
