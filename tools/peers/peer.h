/* Interface of the embedded-peer harnesses (issue 14, docs/bench.md "Embedded peers"):
 * one backend per solver (mpc_core.c, mpc_osqp.c, mpc_tiny.cpp; idqp_core.c,
 * idqp_daqp.c, idqp_osqp.c), driven by host_mpc.c / host_idqp.c on the host and by
 * m4f_main.c on the emulated Cortex-M4F. A binary links exactly one backend. */
#ifndef PEER_H
#define PEER_H
#ifdef __cplusplus
extern "C" {
#endif

#ifdef PEER_FLOAT
typedef float preal;
#else
typedef double preal;
#endif

/* ---- MPC (compiled with -DPEER_P=10 or 20) ---- */
#ifdef PEER_P
#define PEER_NV (2 * PEER_P)
#define PEER_K2(p, n) PEER_P##p##_##n
#define PEER_K1(p, n) PEER_K2(p, n)
#define PEER_K(n) PEER_K1(PEER_P, n)   /* PEER_K(ZETA) -> PEER_P20_ZETA */
#endif

/* One MPC problem: state s0 = [x_c (m), L (kg m^2/s)], last applied input
 * vp = [L_c, u_a], and the L_c bound in force (kg m^2/s). */
typedef struct { preal s0[2], vp[2], vmax_lc; } peer_tick_t;

enum { PEER_MODE_TICK = 0,    /* 1 kHz replay: the firmware's per-tick cap and shift */
       PEER_MODE_WINDOW = 1   /* section 5.1 Monte Carlo: one call per 0.05 s window */ };

int peer_mpc_init(int mode);           /* once; 0 on success */
void peer_mpc_reset(void);             /* forget the warm start (a new run) */
/* Solves; V (2P) = [v_0 .. v_{P-1}]. Returns 0 when the solver reports success at its
 * own tolerance (the core: any code but divergence), else its status. */
int peer_mpc_solve(const peer_tick_t *t, preal *V, int *iters);

/* ---- ID-QP: min 1/2 x'Gx + g'x s.t. Cx >= d (bc_qp.h) ---- */
#define PEER_QP_MMAX 20
typedef struct { int n, m; preal G[9], g[3], C[PEER_QP_MMAX * 3], d[PEER_QP_MMAX]; } peer_qp_t;
int peer_qp_init(void);
int peer_qp_solve(const peer_qp_t *q, preal x[3], int *iters);

extern const char peer_name[];

#ifdef __cplusplus
}
#endif
#endif
