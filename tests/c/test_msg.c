/* bc_msg: the C packers against the cantools vectors of can_vectors.h (generated from
 * can/tpm.dbc by tools/gen_can_vectors.py), error paths, and the special-frame guard.
 * Double build: bytes identical to cantools for every vector. Float build: identical for
 * vectors with float_exact (no field within 0.05 counts of a rounding tie), otherwise
 * each field within one count. Round trips: within half a quantum of the clamped input. */
#include <stdlib.h>
#include <string.h>
#include "bc_test.h"
#include "bc_msg.h"
#include "can_vectors.h"

#define FLOAT_BUILD BC_REAL_IS_FLOAT
/* Half a quantum, plus slack for rounding: float32 computes the count to ~0.01 counts and
 * the value to ~2 ulp of 250; double is exact to round-off. */
#define QTOL(q) (FLOAT_BUILD ? (q) * 0.51 + 5e-5 : (q) * (0.5 + 1e-9) + 1e-12)

static int same_bytes(const uint8_t *a, const uint8_t *b, int n) {
    return memcmp(a, b, (size_t)n) == 0;
}

static void frame_of(uint32_t id, uint8_t dlc, const uint8_t *data, bc_can_frame_t *f) {
    int i;
    f->id = id;
    f->dlc = dlc;
    for (i = 0; i < 8; i++) f->data[i] = i < dlc ? data[i] : 0;
}

static double quantum(const bc_msg_range_t *r, int bits) {
    return ((double)r->max - (double)r->min) / (double)((1ul << bits) - 1ul);
}

/* Field counts of an 8-byte command, in the order p, v, kp, kd, t. */
static void cmd_counts(const uint8_t *d, long c[5]) {
    c[0] = ((long)d[0] << 8) | d[1];
    c[1] = ((long)d[2] << 4) | (d[3] >> 4);
    c[2] = ((long)(d[3] & 0xF) << 8) | d[4];
    c[3] = ((long)d[5] << 4) | (d[6] >> 4);
    c[4] = ((long)(d[6] & 0xF) << 8) | d[7];
}

static void test_cmd_vectors(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    int i, k;
    BC_CHECK(BC_VEC_N_CMD >= 50);
    for (i = 0; i < BC_VEC_N_CMD; i++) {
        const bc_vec_real_t *v = &bc_vec_cmd[i];
        const bc_msg_mit_cfg_t *mc = &cfg.motor[v->motor - 1];
        const bc_msg_range_t *rg[5] = { &mc->p, &mc->v, &mc->kp, &mc->kd, &mc->t };
        const int bits[5] = { 16, 12, 12, 12, 12 };
        bc_msg_cmd_t cmd, back;
        bc_can_frame_t f;
        int motor = 0, rc;
        double got[5];
        cmd.p_des = (real_t)v->in[0];
        cmd.v_des = (real_t)v->in[1];
        cmd.kp = (real_t)v->in[2];
        cmd.kd = (real_t)v->in[3];
        cmd.t_ff = (real_t)v->in[4];
        rc = bc_msg_pack_cmd(&cfg, v->motor, &cmd, &f);
        BC_CHECK(rc == BC_OK);
        BC_CHECK(f.id == v->id && f.dlc == 8);
        BC_CHECK(bc_msg_special_kind(&f) == BC_MSG_SPECIAL_NONE);
        if (!FLOAT_BUILD || v->float_exact) {
            if (!same_bytes(f.data, v->data, 8)) printf("  cmd vector %s\n", v->name);
            BC_CHECK(same_bytes(f.data, v->data, 8));
        } else {
            long a[5], b[5];
            cmd_counts(f.data, a);
            cmd_counts(v->data, b);
            for (k = 0; k < 5; k++) BC_CHECK(labs(a[k] - b[k]) <= 1);
        }
        /* Unpack the reference bytes: cantools' decoded values, near the clamped input. */
        frame_of(v->id, v->dlc, v->data, &f);
        rc = bc_msg_unpack_cmd(&cfg, &f, &motor, &back);
        BC_CHECK(rc == BC_OK && motor == v->motor);
        got[0] = (double)back.p_des;
        got[1] = (double)back.v_des;
        got[2] = (double)back.kp;
        got[3] = (double)back.kd;
        got[4] = (double)back.t_ff;
        for (k = 0; k < 5; k++) {
            double q = quantum(rg[k], bits[k]);
            BC_CHECK_NEAR(got[k], v->decoded[k], FLOAT_BUILD ? 1e-6 * 500.0 : 1e-12);
            BC_CHECK_NEAR(got[k], v->clamped[k], QTOL(q));
        }
    }
}

static void test_reply_vectors(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    int i, k;
    BC_CHECK(BC_VEC_N_REPLY >= 20);
    for (i = 0; i < BC_VEC_N_REPLY; i++) {
        const bc_vec_real_t *v = &bc_vec_reply[i];
        const bc_msg_mit_cfg_t *mc = &cfg.motor[v->motor - 1];
        const bc_msg_range_t *rg[3] = { &mc->p, &mc->v, &mc->t };
        const int bits[3] = { 16, 12, 12 };
        bc_msg_reply_t r, back;
        bc_can_frame_t f;
        double got[3];
        r.motor = v->motor;
        r.p = (real_t)v->in[0];
        r.v = (real_t)v->in[1];
        r.t = (real_t)v->in[2];
        BC_CHECK(bc_msg_pack_reply(&cfg, &r, &f) == BC_OK);
        BC_CHECK(f.id == v->id && f.dlc == 6 && v->dlc == 6);
        if (!FLOAT_BUILD || v->float_exact) {
            if (!same_bytes(f.data, v->data, 6)) printf("  reply vector %s\n", v->name);
            BC_CHECK(same_bytes(f.data, v->data, 6));
        }
        frame_of(v->id, v->dlc, v->data, &f);
        BC_CHECK(bc_msg_unpack_reply(&cfg, &f, &back) == BC_OK);
        BC_CHECK(back.motor == v->motor);
        got[0] = (double)back.p;
        got[1] = (double)back.v;
        got[2] = (double)back.t;
        for (k = 0; k < 3; k++) {
            BC_CHECK_NEAR(got[k], v->decoded[k], FLOAT_BUILD ? 1e-6 * 500.0 : 1e-12);
            BC_CHECK_NEAR(got[k], v->clamped[k], QTOL(quantum(rg[k], bits[k])));
        }
        /* A stock MIT driver replies on ID 0; byte 0 tells the motor. */
        f.id = BC_MSG_ID_REPLY_STOCK;
        BC_CHECK(bc_msg_unpack_reply(&cfg, &f, &back) == BC_OK && back.motor == v->motor);
    }
}

static void test_ref_vectors(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    int i;
    BC_CHECK(BC_VEC_N_REF >= 10);
    for (i = 0; i < BC_VEC_N_REF; i++) {
        const bc_vec_real_t *v = &bc_vec_ref[i];
        bc_msg_ref_t r, back;
        bc_can_frame_t f;
        r.h_ref = (real_t)v->in[0];
        r.torso_ref = (real_t)v->in[1];
        r.mode_request = (uint8_t)v->ints[0];
        r.seq = (uint16_t)v->ints[1];
        BC_CHECK(bc_msg_pack_ref(&cfg, &r, &f) == BC_OK);
        BC_CHECK(f.id == BC_MSG_ID_REF && f.dlc == 8);
        if (!FLOAT_BUILD || v->float_exact) {
            if (!same_bytes(f.data, v->data, 8)) printf("  ref vector %s\n", v->name);
            BC_CHECK(same_bytes(f.data, v->data, 8));
        }
        frame_of(v->id, v->dlc, v->data, &f);
        BC_CHECK(bc_msg_unpack_ref(&cfg, &f, &back) == BC_OK);
        BC_CHECK(back.mode_request == v->ints[0] && back.seq == v->ints[1]);
        BC_CHECK_NEAR(back.h_ref, v->decoded[0], FLOAT_BUILD ? 1e-6 : 1e-14);
        BC_CHECK_NEAR(back.torso_ref, v->decoded[1], FLOAT_BUILD ? 1e-6 : 1e-14);
        BC_CHECK_NEAR(back.h_ref, v->clamped[0], QTOL(quantum(&cfg.h_ref, 16)));
        BC_CHECK_NEAR(back.torso_ref, v->clamped[1], QTOL(quantum(&cfg.torso_ref, 16)));
    }
}

static void test_status_vectors(void) {
    int i;
    BC_CHECK(BC_VEC_N_STATUS >= 10);
    for (i = 0; i < BC_VEC_N_STATUS; i++) {
        const bc_vec_status_t *v = &bc_vec_status[i];
        bc_msg_status_t st, back;
        bc_can_frame_t f;
        st.mode = (uint8_t)v->in[0];
        st.mpc_code = (int8_t)v->in[1];
        st.mpc_iters = (uint16_t)v->in[2];
        st.faults = (uint32_t)v->in[3];
        st.seq = (uint16_t)v->in[4];
        BC_CHECK(bc_msg_pack_status(&st, &f) == BC_OK);
        BC_CHECK(f.id == BC_MSG_ID_STATUS && f.dlc == 8);
        BC_CHECK(same_bytes(f.data, v->data, 8));
        BC_CHECK(bc_msg_unpack_status(&f, &back) == BC_OK);
        BC_CHECK(back.mode == v->decoded[0] && back.mpc_code == v->decoded[1]);
        BC_CHECK(back.mpc_iters == v->decoded[2] && (long)back.faults == v->decoded[3]);
        BC_CHECK(back.seq == v->decoded[4]);
    }
}

static void test_special_frames(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    bc_msg_cmd_t cmd = { BC_R(1.0), BC_R(2.0), BC_R(3.0), BC_R(0.5), BC_R(4.0) };
    bc_can_frame_t f;
    int i, motor = 0;
    BC_CHECK(BC_VEC_N_SPECIAL == 9);
    for (i = 0; i < BC_VEC_N_SPECIAL; i++) {
        const bc_vec_special_t *v = &bc_vec_special[i];
        BC_CHECK(bc_msg_pack_special(v->motor, v->kind, &f) == BC_OK);
        BC_CHECK(f.id == (uint32_t)v->motor && f.dlc == 8 && same_bytes(f.data, v->data, 8));
        BC_CHECK(bc_msg_special_kind(&f) == v->kind);
        BC_CHECK(bc_msg_unpack_cmd(&cfg, &f, &motor, &cmd) == BC_ERR_MSG_SPECIAL);
        BC_CHECK_NEAR(cmd.p_des, 1.0, 0.0);  /* untouched on error */
        f.dlc = 7;
        BC_CHECK(bc_msg_special_kind(&f) == BC_MSG_SPECIAL_NONE);
    }
    BC_CHECK(bc_msg_pack_special(1, BC_MSG_SPECIAL_NONE, &f) == BC_ERR_ARG);
    BC_CHECK(bc_msg_pack_special(1, (bc_msg_special_t)0xFB, &f) == BC_ERR_ARG);
    BC_CHECK(bc_msg_pack_special(0, BC_MSG_SPECIAL_ENTER, &f) == BC_ERR_MSG_RANGE);
    BC_CHECK(bc_msg_pack_special(4, BC_MSG_SPECIAL_ZERO, &f) == BC_ERR_MSG_RANGE);
    /* FF..FB and FF..FF are not special. */
    for (i = 0; i < 8; i++) f.data[i] = 0xFF;
    f.dlc = 8;
    BC_CHECK(bc_msg_special_kind(&f) == BC_MSG_SPECIAL_NONE);
    f.data[7] = 0xFB;
    BC_CHECK(bc_msg_special_kind(&f) == BC_MSG_SPECIAL_NONE);
}

static void test_reject_vectors(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    int i, motor = -7, rc = 0;
    BC_CHECK(BC_VEC_N_REJECT >= 15);
    for (i = 0; i < BC_VEC_N_REJECT; i++) {
        const bc_vec_reject_t *v = &bc_vec_reject[i];
        bc_msg_cmd_t cmd = { BC_R(9.0), BC_R(9.0), BC_R(9.0), BC_R(9.0), BC_R(9.0) };
        bc_msg_reply_t rep = { 9, BC_R(9.0), BC_R(9.0), BC_R(9.0) };
        bc_msg_ref_t ref = { BC_R(9.0), BC_R(9.0), 9, 9 };
        bc_msg_status_t st = { 9, 9, 9, 9, 9 };
        bc_can_frame_t f;
        frame_of(v->id, v->dlc, v->data, &f);
        switch (v->kind) {
        case 0: rc = bc_msg_unpack_cmd(&cfg, &f, &motor, &cmd); break;
        case 1: rc = bc_msg_unpack_reply(&cfg, &f, &rep); break;
        case 2: rc = bc_msg_unpack_ref(&cfg, &f, &ref); break;
        default: rc = bc_msg_unpack_status(&f, &st); break;
        }
        if (rc != v->err) printf("  reject vector %s: %d (%s)\n", v->name, rc, bc_msg_err_str(rc));
        BC_CHECK(rc == v->err);
        /* No state change on rejection. */
        BC_CHECK(motor == -7 && cmd.p_des == BC_R(9.0) && cmd.t_ff == BC_R(9.0));
        BC_CHECK(rep.motor == 9 && rep.p == BC_R(9.0) && ref.h_ref == BC_R(9.0));
        BC_CHECK(ref.seq == 9 && st.mode == 9 && st.faults == 9);
    }
}

/* Packing refuses NaN/Inf and bad ids without touching the output; clamps the rest. */
static void test_pack_errors(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    const real_t bad[3] = { (real_t)NAN, (real_t)INFINITY, -(real_t)INFINITY };
    bc_msg_cmd_t cmd = { BC_R(0.0), BC_R(0.0), BC_R(10.0), BC_R(1.0), BC_R(0.0) };
    bc_msg_reply_t rep = { 1, BC_R(0.0), BC_R(0.0), BC_R(0.0) };
    bc_msg_ref_t ref = { BC_R(0.9), BC_R(1.5), BC_MSG_REQ_BALANCE, 1 };
    bc_can_frame_t f;
    int i, k;
    for (k = 0; k < 3; k++) {
        for (i = 0; i < 5; i++) {
            bc_msg_cmd_t c = cmd;
            real_t *field[5] = { &c.p_des, &c.v_des, &c.kp, &c.kd, &c.t_ff };
            *field[i] = bad[k];
            memset(&f, 0xA5, sizeof f);
            BC_CHECK(bc_msg_pack_cmd(&cfg, 1, &c, &f) == BC_ERR_NUMERIC);
            BC_CHECK(f.id == 0xA5A5A5A5u && f.data[0] == 0xA5);
        }
        rep.v = bad[k];
        BC_CHECK(bc_msg_pack_reply(&cfg, &rep, &f) == BC_ERR_NUMERIC);
        rep.v = BC_R(0.0);
        ref.torso_ref = bad[k];
        BC_CHECK(bc_msg_pack_ref(&cfg, &ref, &f) == BC_ERR_NUMERIC);
        ref.torso_ref = BC_R(1.5);
    }
    BC_CHECK(bc_msg_pack_cmd(&cfg, 0, &cmd, &f) == BC_ERR_MSG_RANGE);
    BC_CHECK(bc_msg_pack_cmd(&cfg, 4, &cmd, &f) == BC_ERR_MSG_RANGE);
    BC_CHECK(bc_msg_pack_cmd(NULL, 1, &cmd, &f) == BC_ERR_ARG);
    BC_CHECK(bc_msg_pack_cmd(&cfg, 1, NULL, &f) == BC_ERR_ARG);
    BC_CHECK(bc_msg_pack_cmd(&cfg, 1, &cmd, NULL) == BC_ERR_ARG);
    rep.motor = 4;
    BC_CHECK(bc_msg_pack_reply(&cfg, &rep, &f) == BC_ERR_MSG_RANGE);
    ref.mode_request = BC_MSG_REQ_MAX + 1;
    BC_CHECK(bc_msg_pack_ref(&cfg, &ref, &f) == BC_ERR_MSG_RANGE);
    BC_CHECK(bc_msg_pack_status(NULL, &f) == BC_ERR_ARG);
    BC_CHECK(bc_msg_unpack_status(&f, NULL) == BC_ERR_ARG);
    /* Error strings: module codes and core codes. */
    BC_CHECK(strcmp(bc_msg_err_str(BC_ERR_MSG_DLC), "wrong CAN data length") == 0);
    BC_CHECK(strcmp(bc_msg_err_str(BC_ERR_MSG_SPECIAL), bc_msg_err_str(BC_ERR_MSG_RANGE)) != 0);
    BC_CHECK(strcmp(bc_msg_err_str(BC_ERR_ARG), bc_err_str(BC_ERR_ARG)) == 0);
}

static void test_cfg(void) {
    bc_msg_cfg_t cfg;
    const bc_msg_cfg_t def = BC_MSG_CFG_DEFAULT;
    bc_msg_cfg_default(&cfg);
    BC_CHECK(memcmp(&cfg, &def, sizeof cfg) == 0);
    BC_CHECK(bc_msg_cfg_check(&cfg) == BC_OK);
    BC_CHECK_NEAR(cfg.motor[2].t.max, 250.0, 0.0);
    BC_CHECK_NEAR(cfg.motor[0].p.min, -12.5, 0.0);
    BC_CHECK_NEAR(cfg.motor[1].v.max, 65.0, 0.0);
    /* velocity quantum as SPEC section 7 states, ~0.03 rad/s */
    BC_CHECK_NEAR(quantum(&cfg.motor[0].v, 12), 130.0 / 4095.0, 1e-7);
    cfg.motor[1].kd.max = cfg.motor[1].kd.min;
    BC_CHECK(bc_msg_cfg_check(&cfg) == BC_ERR_CONFIG);
    bc_msg_cfg_default(&cfg);
    cfg.torso_ref.max = (real_t)NAN;
    BC_CHECK(bc_msg_cfg_check(&cfg) == BC_ERR_CONFIG);
    BC_CHECK(bc_msg_cfg_check(NULL) == BC_ERR_ARG);
}

/* Quantiser: exact counts at the ends and at ties (half to even, as cantools). */
static void test_quantise(void) {
    const bc_msg_range_t r = { BC_R(0.0), BC_R(4095.0) };   /* 1 count per unit, exact */
    const bc_msg_range_t t = { BC_R(-250.0), BC_R(250.0) };
    BC_CHECK(bc_msg_quantise(&r, 12, 0xFFFu, BC_R(2.5)) == 2u);
    BC_CHECK(bc_msg_quantise(&r, 12, 0xFFFu, BC_R(3.5)) == 4u);
    BC_CHECK(bc_msg_quantise(&r, 12, 0xFFFu, BC_R(3.49)) == 3u);
    BC_CHECK(bc_msg_quantise(&r, 12, 0xFFFu, BC_R(3.51)) == 4u);
    BC_CHECK(bc_msg_quantise(&r, 12, 0xFFFu, BC_R(-1.0)) == 0u);
    BC_CHECK(bc_msg_quantise(&r, 12, 0xFFFu, BC_R(5000.0)) == 4095u);
    BC_CHECK(bc_msg_quantise(&r, 12, 100u, BC_R(5000.0)) == 100u);
    BC_CHECK(bc_msg_quantise(&t, 12, 0xFFFu, BC_R(-250.0)) == 0u);
    BC_CHECK(bc_msg_quantise(&t, 12, 0xFFFu, BC_R(250.0)) == 4095u);
    BC_CHECK_NEAR(bc_msg_dequantise(&t, 12, 4095u), 250.0, 1e-4);
    BC_CHECK_NEAR(bc_msg_dequantise(&t, 12, 0u), -250.0, 0.0);
}

/* Property: no command, however extreme, packs to a special frame; p count <= 0xFFFE;
 * in-range values round-trip within half a quantum. */
static void test_no_collision_and_roundtrip(void) {
    const bc_msg_cfg_t cfg = BC_MSG_CFG_DEFAULT;
    const bc_msg_mit_cfg_t *mc = &cfg.motor[0];
    const double ext[7] = { -1e30, -12.5, 0.0, 4.9, 12.5, 500.0, 1e30 };
    unsigned s = 12345u;
    int i, motor;
    bc_can_frame_t f;
    bc_msg_cmd_t c, back;
    for (i = 0; i < 20000; i++) {
        int pick = i < 16807 ? i : -1;  /* 7^5 combinations of extremes, then random */
        if (pick >= 0) {
            c.p_des = (real_t)ext[pick % 7];
            c.v_des = (real_t)ext[(pick / 7) % 7] * (real_t)13.0;
            c.kp = (real_t)ext[(pick / 49) % 7];
            c.kd = (real_t)ext[(pick / 343) % 7];
            c.t_ff = (real_t)ext[(pick / 2401) % 7] * (real_t)20.0;
        } else {
            c.p_des = (real_t)bc_test_uniform(&s, -12.5, 12.5);
            c.v_des = (real_t)bc_test_uniform(&s, -65.0, 65.0);
            c.kp = (real_t)bc_test_uniform(&s, 0.0, 500.0);
            c.kd = (real_t)bc_test_uniform(&s, 0.0, 5.0);
            c.t_ff = (real_t)bc_test_uniform(&s, -250.0, 250.0);
        }
        if (bc_msg_pack_cmd(&cfg, 1 + i % 3, &c, &f) != BC_OK) { BC_CHECK(0); continue; }
        if (bc_msg_special_kind(&f) != BC_MSG_SPECIAL_NONE) BC_CHECK(0);
        if (((f.data[0] << 8) | f.data[1]) > 0xFFFE) BC_CHECK(0);
        if (pick < 0) {
            double pmax = (double)mc->p.min + 65534.0 * quantum(&mc->p, 16);
            double pc = (double)c.p_des > pmax ? pmax : (double)c.p_des;
            BC_CHECK(bc_msg_unpack_cmd(&cfg, &f, &motor, &back) == BC_OK);
            BC_CHECK(motor == 1 + i % 3);
            BC_CHECK_NEAR(back.p_des, pc, QTOL(quantum(&mc->p, 16)));
            BC_CHECK_NEAR(back.v_des, c.v_des, QTOL(quantum(&mc->v, 12)));
            BC_CHECK_NEAR(back.kp, c.kp, QTOL(quantum(&mc->kp, 12)));
            BC_CHECK_NEAR(back.kd, c.kd, QTOL(quantum(&mc->kd, 12)));
            BC_CHECK_NEAR(back.t_ff, c.t_ff, QTOL(quantum(&mc->t, 12)));
        }
    }
    /* The worst case by hand: every field at its top, t_ff on FC/FD/FE. */
    c.p_des = BC_R(12.5);
    c.v_des = BC_R(65.0);
    c.kp = BC_R(500.0);
    c.kd = BC_R(5.0);
    c.t_ff = BC_R(250.0);
    BC_CHECK(bc_msg_pack_cmd(&cfg, 2, &c, &f) == BC_OK);
    BC_CHECK(f.data[0] == 0xFF && f.data[1] == 0xFE && f.data[7] == 0xFF);
}

/* Status mapping: iterations saturate at 255, faults keep bits 0..23, code is signed. */
static void test_status_mapping(void) {
    bc_msg_status_t st = { 3, -128, 1000, 0xFF123456u, 0xBEEF }, back;
    bc_can_frame_t f;
    BC_CHECK(bc_msg_pack_status(&st, &f) == BC_OK);
    BC_CHECK(f.data[1] == 0x80 && f.data[2] == 0xFF);
    BC_CHECK(f.data[3] == 0x12 && f.data[4] == 0x34 && f.data[5] == 0x56);
    BC_CHECK(bc_msg_unpack_status(&f, &back) == BC_OK);
    BC_CHECK(back.mpc_code == -128 && back.mpc_iters == 255 && back.faults == 0x123456u);
    BC_CHECK(back.seq == 0xBEEF && back.mode == 3);
}

const bc_test_case_t bc_tests_msg[] = {
    { "cmd_vectors", test_cmd_vectors },
    { "reply_vectors", test_reply_vectors },
    { "ref_vectors", test_ref_vectors },
    { "status_vectors", test_status_vectors },
    { "special_frames", test_special_frames },
    { "reject_vectors", test_reject_vectors },
    { "pack_errors", test_pack_errors },
    { "cfg", test_cfg },
    { "quantise", test_quantise },
    { "no_collision_and_roundtrip", test_no_collision_and_roundtrip },
    { "status_mapping", test_status_mapping },
};
const int bc_tests_msg_count = (int)(sizeof bc_tests_msg / sizeof bc_tests_msg[0]);
