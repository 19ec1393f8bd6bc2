/* Host tool for tests/py/test_wire.py: fills each tpm LCM type with fixed values, encodes
 * it with the lcm-gen C code, and prints "<type> <fingerprint hex> <encoded hex>", one line
 * per type. With "decode <type> <hex>", decodes the bytes with the C code and prints
 * "<rc> <re-encoded hex>" (rc < 0: rejected, as the firmware receiver would), so the Python
 * test can check both directions. The values must match FIXED in test_wire.py. */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include "tpm_joint_state_t.h"
#include "tpm_joint_command_t.h"
#include "tpm_reference_t.h"
#include "tpm_controller_status_t.h"
#include "tpm_bench_record_t.h"

#define MAXBUF 512

static void put_hex(const unsigned char *b, int n) {
    int i;
    for (i = 0; i < n; i++) printf("%02x", b[i]);
}

static int from_hex(const char *s, unsigned char *b, int max) {
    int n = 0;
    while (s[0] && s[1] && n < max) {
        unsigned v;
        if (sscanf(s, "%2x", &v) != 1) return -1;
        b[n++] = (unsigned char)v;
        s += 2;
    }
    return n;
}

static void fill(tpm_joint_state_t *js, tpm_joint_command_t *jc, tpm_reference_t *rf,
                 tpm_controller_status_t *cs) {
    memset(js, 0, sizeof *js);
    memset(jc, 0, sizeof *jc);
    memset(rf, 0, sizeof *rf);
    memset(cs, 0, sizeof *cs);
    js->utime = 1234567890123LL;
    js->seq = 42;
    js->q[0] = 0.9381; js->q[1] = 1.3832; js->q[2] = -0.7505;
    js->qd[0] = 0.125; js->qd[1] = -2.5; js->qd[2] = 1e-3;
    jc->utime = 1234567890123LL;
    jc->seq = 42;
    jc->tau[0] = -35.5; jc->tau[1] = 120.25; jc->tau[2] = -0.001;
    jc->mode = 2;
    jc->mpc_code = -3;
    jc->mpc_iters = 300;
    jc->mpc_grad_norm = 1.5e-7;
    jc->faults = (int32_t)0x80000005u;
    rf->utime = -1;
    rf->h_ref = 0.9;
    rf->torso_ref = 1.5707963267948966;
    rf->mode_request = 1;
    cs->utime = 9007199254740993LL;  /* 2^53 + 1: not exact in a double */
    cs->seq = -7;
    cs->alip[0] = 0.0125; cs->alip[1] = -1.75;
    cs->plan[0] = -1.5; cs->plan[1] = 12.0;
    cs->faults = 0x7FFFFFFF;
    cs->mode = -128;
    cs->n_bad_fingerprint = 1; cs->n_truncated = 2; cs->n_out_of_range = 3;
    cs->n_stale = 4; cs->n_duplicate = 5;
    cs->tick_us = 35.25; cs->mpc_us = 410.5;
}

static void fill_bench(tpm_bench_record_t *br) {
    memset(br, 0, sizeof *br);
    br->seq = 1499;
    br->t_s = 1.499;
    br->q[0] = 0.9381; br->q[1] = 1.3832; br->q[2] = -0.7505;
    br->qd[0] = 0.125; br->qd[1] = -2.5; br->qd[2] = 1e-3;
    br->tau[0] = -35.5; br->tau[1] = 250.0; br->tau[2] = -0.001;
    br->h_ref = 0.8;
    br->torso_ref = 1.5707963267948966;
    br->enable = 1;
    br->fresh = 0;
    br->mode = 3;
    br->faults = (int32_t)0x80000005u;
    br->mpc_code = -2;
    br->mpc_iters = 30;
    br->mpc_grad_norm = 1.5e-7;
    br->mpc_solved = 1;
    br->solve_us = 12.75;
    br->alip[0] = 0.0125; br->alip[1] = -1.75;
    br->plan[0] = -1.5; br->plan[1] = 12.0;
}

#define DUMP(T, v) do { unsigned char b_[MAXBUF]; int n_ = T##_encode(b_, 0, MAXBUF, v); \
    if (n_ != T##_encoded_size(v)) return 2; \
    printf("%s %016llx ", #T, (unsigned long long)__##T##_get_hash()); \
    put_hex(b_, n_); printf("\n"); } while (0)

#define DECODE(T) do { if (strcmp(type, #T) == 0) { T m_; unsigned char o_[MAXBUF]; \
    int rc_ = T##_decode(buf, 0, n, &m_); printf("%d ", rc_); \
    if (rc_ >= 0) { int k_ = T##_encode(o_, 0, MAXBUF, &m_); put_hex(o_, k_); \
        T##_decode_cleanup(&m_); } \
    printf("\n"); return 0; } } while (0)

int main(int argc, char **argv) {
    tpm_joint_state_t js;
    tpm_joint_command_t jc;
    tpm_reference_t rf;
    tpm_controller_status_t cs;
    tpm_bench_record_t br;
    if (argc == 4 && strcmp(argv[1], "decode") == 0) {
        const char *type = argv[2];
        static unsigned char buf[MAXBUF];
        int n = from_hex(argv[3], buf, MAXBUF);
        if (n < 0) return 2;
        DECODE(tpm_joint_state_t);
        DECODE(tpm_joint_command_t);
        DECODE(tpm_reference_t);
        DECODE(tpm_controller_status_t);
        DECODE(tpm_bench_record_t);
        return 3;
    }
    if (argc != 1) return 2;
    fill(&js, &jc, &rf, &cs);
    DUMP(tpm_joint_state_t, &js);
    DUMP(tpm_joint_command_t, &jc);
    DUMP(tpm_reference_t, &rf);
    DUMP(tpm_controller_status_t, &cs);
    fill_bench(&br);
    DUMP(tpm_bench_record_t, &br);
    return 0;
}
