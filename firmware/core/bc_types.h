/* Scalar type, maths wrappers and error codes shared by the whole core.
 * One switch chooses the precision: -DBC_REAL_IS_FLOAT=1 (float32, Cortex-M4F)
 * or 0 (float64, host and Cortex-M7). */
#ifndef BC_TYPES_H
#define BC_TYPES_H
#include <stdint.h>
#include <math.h>

#ifndef BC_REAL_IS_FLOAT
#define BC_REAL_IS_FLOAT 0
#endif

#if BC_REAL_IS_FLOAT
typedef float real_t;
#define BC_R(x) (x##f)
#define bc_sqrt  sqrtf
#define bc_log   logf
#define bc_exp   expf
#define bc_fabs  fabsf
#define bc_sin   sinf
#define bc_cos   cosf
#define bc_cosh  coshf
#define bc_sinh  sinhf
#define BC_EPS   BC_R(1.1920929e-07)
#define BC_REAL_MAX BC_R(3.0e38)
#else
typedef double real_t;
#define BC_R(x) (x)
#define bc_sqrt  sqrt
#define bc_log   log
#define bc_exp   exp
#define bc_fabs  fabs
#define bc_sin   sin
#define bc_cos   cos
#define bc_cosh  cosh
#define bc_sinh  sinh
#define BC_EPS   2.220446049250313e-16
#define BC_REAL_MAX 1.0e300
#endif

/* Finite test without relying on isfinite() under -ffast-math: x - x is 0 only for
 * finite x (NaN - NaN and Inf - Inf are NaN, and NaN != NaN). */
static inline int bc_isfinite(real_t x) { real_t d = x - x; return d == d; }

static inline real_t bc_clamp(real_t x, real_t lo, real_t hi) {
    return x < lo ? lo : (x > hi ? hi : x);
}
static inline real_t bc_min(real_t a, real_t b) { return a < b ? a : b; }
static inline real_t bc_max(real_t a, real_t b) { return a > b ? a : b; }

/* Errors: negative codes; 0 is success. Solver outcomes are reported separately. */
typedef enum {
    BC_OK = 0,
    BC_ERR_ARG = -1,        /* null pointer or bad argument */
    BC_ERR_CONFIG = -2,     /* configuration out of range (e.g. horizon > BC_P_MAX) */
    BC_ERR_NOT_PD = -3,     /* matrix not positive definite */
    BC_ERR_INFEASIBLE = -4, /* QP constraints cannot be met */
    BC_ERR_MAXITER = -5,    /* iteration cap reached without convergence */
    BC_ERR_NUMERIC = -6     /* NaN/Inf met */
} bc_err_t;

const char *bc_err_str(int err);

/* Natural log for x > 0 with a fixed, short instruction count (no libm call): exponent
 * split plus an atanh series on [sqrt(1/2), sqrt(2)); error within a few ulp. Inputs
 * <= 1e-30 (or NaN) are treated as 1e-30. */
real_t bc_log_fast(real_t x);

#define BC_NQ 3   /* joints: ankle, knee, hip */
#define BC_NS 2   /* ALIP state [x_c (m), L (kg m^2/s)] */
#define BC_NV 2   /* MPC input [L_c (kg m^2/s), u_a (N m)] */
#ifndef BC_P_MAX
#define BC_P_MAX 20
#endif
#endif
