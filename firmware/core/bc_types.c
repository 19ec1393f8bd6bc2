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
