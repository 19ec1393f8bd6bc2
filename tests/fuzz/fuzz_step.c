/* libFuzzer target over the controller tick (bc_ctrl_step and its split forms).
 *
 * The fuzz bytes are decoded into one configuration and a sequence of at most
 * FUZZ_TICKS_MAX ticks. Every field of a tick is either a raw real_t bit pattern (NaN,
 * Inf, denormals, huge values) or a small perturbation of the nominal stance, so that
 * the fuzzer reaches BALANCE with the MPC and the ID-QP running as well as the rejection
 * paths. Checked after every call: every torque finite and |tau| <= tau_max, mode one of
 * STANDBY/BALANCE/FAULT, faults only known bits and (faults != 0) == (mode == FAULT),
 * reject a known reason that latches FAULT only as the reject_max-th in a row, the MPC code
 * a seed break code.
 *
 * Layout: byte 0 config (bit 0 horizon 10/20, bit 1 NGD, bits 2-3 MPC period 1..4,
 * bit 4 seed capture form, bit 5 Euler); then per tick
 *   op     bits 0-2 kind (0-4 bc_ctrl_step, 5 fast + mpc step, 6 no input, 7 reset),
 *          bit 3 raw seq (4 bytes), bit 4 raw t_us (4 bytes), bit 5 enable off,
 *          bit 6 seq/t step from one more byte (0 = duplicate)
 *   mask   bit i: field i raw (sizeof(real_t) bytes), else one signed byte of offset;
 *          fields q0 q1 q2 qd0 qd1 qd2 h_ref th_ref.
 * Missing bytes read as zero (a nominal tick). Built by mk/fuzz.mk in both precisions. */
#include <stddef.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "bc_ctrl.h"

#define FUZZ_TICKS_MAX 200

typedef struct { const uint8_t *p; size_t n, i; } rd_t;

static uint8_t rd_u8(rd_t *r) { return r->i < r->n ? r->p[r->i++] : 0u; }

static uint32_t rd_u32(rd_t *r) {
    uint32_t v = 0u;
    int k;
    for (k = 0; k < 4; k++) v |= (uint32_t)rd_u8(r) << (8 * k);
    return v;
}

static real_t rd_raw(rd_t *r) {
    uint8_t b[sizeof(real_t)];
    real_t x;
    size_t k;
    for (k = 0; k < sizeof b; k++) b[k] = rd_u8(r);
    memcpy(&x, b, sizeof x);
    return x;
}

static void check(const bc_ctrl_t *c, const bc_output_t *o) {
    int i;
    const real_t lim = c->cfg->idqp.tau_max;
    for (i = 0; i < BC_NQ; i++) {
        if (!bc_isfinite(o->tau[i])) abort();
        if (o->tau[i] > lim || o->tau[i] < -lim) abort();
    }
    if (o->mode != BC_MODE_STANDBY && o->mode != BC_MODE_BALANCE && o->mode != BC_MODE_FAULT)
        abort();
    if (o->faults & ~0xFFu) abort();
    if ((o->faults != 0u) != (o->mode == BC_MODE_FAULT)) abort();
    if (o->reject < BC_REJ_NONE || o->reject >= BC_REJ_N) abort();
    /* a rejected sample is held; only the reject_max-th in a row latches */
    if (o->reject != BC_REJ_NONE && (c->isr.reject_streak < 1
        || (c->isr.reject_streak >= c->cfg->reject_max && o->mode != BC_MODE_FAULT)))
        abort();
    if (o->mpc_code < BC_MPC_DIVERGED || o->mpc_code > BC_MPC_ZERO_CHANGE) abort();
    if ((int)c->isr.mode != o->mode) abort();
}

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size);

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size) {
    static bc_ctrl_cfg_t cfg;
    static bc_ctrl_t ctrl;
    static const real_t nominal[8] = {
        BC_R(0.938072446795394), BC_R(1.3836546090503896), BC_R(-0.7509307290508871),
        BC_R(0.0), BC_R(0.0), BC_R(0.0), BC_R(0.9), BC_R(1.5707963267948966)};
    static const real_t step[8] = {
        BC_R(0.004), BC_R(0.004), BC_R(0.004), BC_R(0.05), BC_R(0.05), BC_R(0.05),
        BC_R(0.002), BC_R(0.004)};
    rd_t r;
    uint8_t c0;
    uint32_t seq = 0u, t_us = 0u;
    int tick;
    r.p = data; r.n = size; r.i = 0;
    c0 = rd_u8(&r);
    bc_ctrl_cfg_default(&cfg);
    cfg.mpc.horizon = (c0 & 1u) ? 10 : 20;
    cfg.mpc.solver = (c0 & 2u) ? BC_SOLVER_NGD : BC_SOLVER_NEWTON;
    cfg.mpc_period_ticks = 1 + (int)((c0 >> 2) & 3u);
    cfg.mpc.cp_form = (c0 & 16u) ? BC_CP_SEED : BC_CP_DCM;
    cfg.mpc.disc = (c0 & 32u) ? BC_DISC_EULER : BC_DISC_ZOH;
    if (bc_ctrl_init(&ctrl, &cfg) != BC_OK) abort();
    for (tick = 0; tick < FUZZ_TICKS_MAX && (tick == 0 || r.i < r.n); tick++) {
        bc_input_t in;
        bc_output_t out;
        uint8_t op = rd_u8(&r), mask = rd_u8(&r), kind = op & 7u;
        real_t f[8];
        int k;
        uint32_t ds = 1u, dt = 1000u;
        memset(&out, 0, sizeof out);
        for (k = 0; k < 8; k++)
            f[k] = (mask >> k) & 1u ? rd_raw(&r)
                                    : nominal[k] + step[k] * (real_t)(int8_t)rd_u8(&r);
        if (op & 64u) {
            uint8_t b = rd_u8(&r);
            ds = (uint32_t)(b & 15u);  /* 0: duplicate */
            dt = 250u * (uint32_t)(b >> 4);
        }
        seq = (op & 8u) ? rd_u32(&r) : seq + ds;
        t_us = (op & 16u) ? rd_u32(&r) : t_us + dt;
        in.seq = seq; in.t_us = t_us;
        for (k = 0; k < BC_NQ; k++) { in.q[k] = f[k]; in.qd[k] = f[3 + k]; }
        in.h_ref = f[6]; in.th_ref = f[7];
        in.enable = (op & 32u) ? 0 : 1;
        if (kind <= 4u) {
            bc_ctrl_step(&ctrl, &in, &out);
        } else if (kind == 5u) {
            bc_ctrl_fast_step(&ctrl, &in, &out);
            check(&ctrl, &out);
            bc_ctrl_mpc_step(&ctrl);
        } else if (kind == 6u) {
            bc_ctrl_no_input(&ctrl, t_us, &out);
        } else {
            bc_ctrl_reset(&ctrl);
            bc_ctrl_step(&ctrl, &in, &out);
        }
        check(&ctrl, &out);
    }
    return 0;
}
