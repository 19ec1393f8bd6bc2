#include "bc_types.h"

const char *bc_err_str(int err) {
    switch (err) {
    case BC_OK: return "ok";
    case BC_ERR_ARG: return "bad argument";
    case BC_ERR_CONFIG: return "configuration out of range";
    case BC_ERR_NOT_PD: return "matrix not positive definite";
    case BC_ERR_INFEASIBLE: return "constraints infeasible";
    case BC_ERR_MAXITER: return "iteration cap reached";
    case BC_ERR_NUMERIC: return "NaN or Inf met";
    default: return "unknown error";
    }
}

real_t bc_log_fast(real_t x) {
    const real_t ln2 = BC_R(0.69314718055994531);
    const real_t sqrt2 = BC_R(1.4142135623730951);
    real_t m, t, t2, poly;
    int e;
    if (!(x > BC_R(1e-30))) x = BC_R(1e-30);
    if (!(x < BC_REAL_MAX)) x = BC_REAL_MAX;
#if BC_REAL_IS_FLOAT
    {
        union { float f; uint32_t u; } v;
        v.f = x;
        e = (int)((v.u >> 23) & 0xFFu) - 127;
        v.u = (v.u & 0x007FFFFFu) | 0x3F800000u;
        m = v.f;
    }
#else
    {
        union { double f; uint64_t u; } v;
        v.f = x;
        e = (int)((v.u >> 52) & 0x7FFu) - 1023;
        v.u = (v.u & 0x000FFFFFFFFFFFFFull) | 0x3FF0000000000000ull;
        m = v.f;
    }
#endif
    if (m > sqrt2) { m *= BC_R(0.5); e++; }
    /* log m = 2 atanh(t), t = (m - 1)/(m + 1), |t| <= 0.1716 */
    t = (m - BC_R(1.0)) / (m + BC_R(1.0));
    t2 = t * t;
#if BC_REAL_IS_FLOAT
    poly = BC_R(1.0) + t2 * (BC_R(1.0) / BC_R(3.0) + t2 * (BC_R(0.2) + t2 * (BC_R(1.0) / BC_R(7.0)
         + t2 * (BC_R(1.0) / BC_R(9.0)))));
#else
    poly = 1.0 + t2 * (1.0 / 3 + t2 * (1.0 / 5 + t2 * (1.0 / 7 + t2 * (1.0 / 9 + t2 * (1.0 / 11
         + t2 * (1.0 / 13 + t2 * (1.0 / 15 + t2 * (1.0 / 17 + t2 * (1.0 / 19 + t2 * (1.0 / 21))))))))));
#endif
    return (real_t)e * ln2 + BC_R(2.0) * t * poly;
}
