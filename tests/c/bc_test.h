/* Minimal unit-test harness: small enough to run on QEMU Cortex-M with semihosting.
 * Each test is `void test_x(void)`; failures are counted, never abort, and main()
 * returns the failure count (non-zero exit = failure). Output goes through printf,
 * which the host libc or newlib's semihosting provides. */
#ifndef BC_TEST_H
#define BC_TEST_H
#include <stdio.h>
#include <math.h>

extern int bc_test_failures;
extern int bc_test_checks;

#define BC_CHECK(cond) do { bc_test_checks++; if (!(cond)) { bc_test_failures++; \
    printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond); } } while (0)

/* |a - b| <= tol, printed with values on failure. */
#define BC_CHECK_NEAR(a, b, tol) do { double a_ = (double)(a), b_ = (double)(b); \
    bc_test_checks++; if (!(fabs(a_ - b_) <= (double)(tol))) { bc_test_failures++; \
    printf("FAIL %s:%d: %s = %.9g, %s = %.9g, tol %.3g\n", __FILE__, __LINE__, \
           #a, a_, #b, b_, (double)(tol)); } } while (0)

typedef void (*bc_test_fn)(void);
typedef struct { const char *name; bc_test_fn fn; } bc_test_case_t;

/* Deterministic PRNG for random test points (xorshift32), portable across targets. */
static inline double bc_test_rand(unsigned *s) {
    unsigned x = *s; x ^= x << 13; x ^= x >> 17; x ^= x << 5; *s = x;
    return (double)(x & 0xFFFFFFu) / (double)0xFFFFFFu;  /* [0, 1] */
}
static inline double bc_test_uniform(unsigned *s, double lo, double hi) {
    return lo + (hi - lo) * bc_test_rand(s);
}
#endif
