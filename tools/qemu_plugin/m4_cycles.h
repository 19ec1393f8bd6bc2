/* Cycle model of the Cortex-M4 (with FPv4-SP) for the QEMU plugin (insn_count.c), from
 * the instruction timing tables of the Cortex-M4 TRM (r0p1, section 3.3 and the FPU's
 * 7.2). QEMU models no pipeline; this turns each executed Thumb instruction into cycles:
 *
 *   class                                   cycles
 *   data processing, MUL/MLA/MLS, long MUL  1
 *   SDIV/UDIV                               12 (the TRM's 2..12, data-dependent: the bound)
 *   LDR/STR single (any width)              2; 1 right after another load/store single
 *                                           in the same block (the TRM's pipelining of
 *                                           neighbouring loads and stores: N + 1 for N)
 *   LDRD/STRD                               3 (1 + N, N = 2)
 *   LDM/STM/PUSH/POP (N registers)          1 + N
 *   branch not taken                        1
 *   branch taken, BL, BX, POP {pc}, ...     1 + P (P = refill, the TRM's 1..3, option)
 *   TBB/TBH                                 2 + P
 *   VADD/VSUB/VMUL/VNMUL/VCMP/VCVT/VMOV...  1
 *   VMLA/VMLS/VNMLA/VNMLS/VFMA/VFMS/VFN*    3
 *   VDIV, VSQRT                             14
 *   VLDR/VSTR                               2
 *   VLDM/VSTM/VPUSH/VPOP (N words)          1 + N
 *   VMOV two core registers <-> FP          2
 *
 * Flash wait states (option ws = W): the core waits W cycles for each non-sequential
 * fetch (taken branches: the refill) and for each PC-relative (literal pool) load;
 * sequential fetches are taken to be hidden by a prefetch buffer (an STM32 ART-like
 * accelerator). Not modelled: exception entry/exit (12 cycles each), contention between
 * the data and instruction buses, wait states of data in flash other than literals, the
 * pipelining exceptions the TRM lists for loads after stores and register-offset stores,
 * and the folding of IT instructions (counted 1).
 *
 * Header-only so that the kernel checks can exercise the decoder on the host too. */
#ifndef BC_M4_CYCLES_H
#define BC_M4_CYCLES_H
#include <stdint.h>
#include <stddef.h>

enum {
    M4_BR_NONE = 0,     /* not a branch */
    M4_BR_COND = 1,     /* may fall through */
    M4_BR_ALWAYS = 2    /* always leaves the straight line (B, BL, BX, pop pc, ...) */
};

typedef struct {
    unsigned cycles;    /* static cycles, without the refill of a taken branch */
    int branch;         /* M4_BR_* */
    int ldst_single;    /* a pipelinable load/store single (LDR/STR family) */
    int literal;        /* a PC-relative load: a flash access (wait states) */
} m4_insn_t;

static inline unsigned m4_popcount16(unsigned x) {
    unsigned n = 0;
    x &= 0xFFFFu;
    while (x) { n += x & 1u; x >>= 1; }
    return n;
}

/* Decodes one Thumb instruction (2 or 4 bytes, little-endian halfwords). prev_ldst: the
 * previous instruction of the block was a load/store single. */
static inline m4_insn_t m4_classify(const uint8_t *b, size_t size, int prev_ldst) {
    m4_insn_t r = { 1u, M4_BR_NONE, 0, 0 };
    unsigned hw1 = (unsigned)b[0] | (unsigned)b[1] << 8;
    if (size == 2) {
        if ((hw1 & 0xF800u) == 0x4800u) {                       /* LDR literal */
            r.ldst_single = 1; r.literal = 1;
        } else if ((hw1 & 0xF000u) == 0x5000u || (hw1 & 0xE000u) == 0x6000u
                   || (hw1 & 0xF000u) == 0x8000u || (hw1 & 0xF000u) == 0x9000u) {
            r.ldst_single = 1;                                   /* LDR/STR (B, H) */
        } else if ((hw1 & 0xF600u) == 0xB400u) {                 /* PUSH / POP */
            unsigned n = m4_popcount16(hw1 & 0xFFu) + ((hw1 >> 8) & 1u);
            r.cycles = 1u + n;
            if ((hw1 & 0x0900u) == 0x0900u) r.branch = M4_BR_ALWAYS;   /* POP {.., pc} */
        } else if ((hw1 & 0xF000u) == 0xC000u) {                 /* LDM / STM */
            r.cycles = 1u + m4_popcount16(hw1 & 0xFFu);
        } else if ((hw1 & 0xF000u) == 0xD000u && (hw1 & 0x0E00u) != 0x0E00u) {
            r.branch = M4_BR_COND;                               /* B<cond> */
        } else if ((hw1 & 0xF800u) == 0xE000u) {
            r.branch = M4_BR_ALWAYS;                             /* B */
        } else if ((hw1 & 0xF500u) == 0xB100u) {
            r.branch = M4_BR_COND;                               /* CBZ / CBNZ */
        } else if ((hw1 & 0xFF00u) == 0x4700u) {
            r.branch = M4_BR_ALWAYS;                             /* BX / BLX reg */
        } else if ((hw1 & 0xFF00u) == 0x4400u || (hw1 & 0xFF00u) == 0x4600u) {
            if ((hw1 & 0x87u) == 0x87u) r.branch = M4_BR_ALWAYS; /* ADD/MOV pc, Rm */
        }
        if (r.ldst_single && prev_ldst) r.cycles = 1u; else if (r.ldst_single) r.cycles = 2u;
        return r;
    }
    {
        unsigned hw2 = (unsigned)b[2] | (unsigned)b[3] << 8;
        if ((hw1 & 0xFE40u) == 0xE800u) {                        /* LDM/STM (.W), PUSH/POP.W */
            r.cycles = 1u + m4_popcount16(hw2);
            if ((hw1 & 0x0010u) && (hw2 & 0x8000u)) r.branch = M4_BR_ALWAYS;
        } else if ((hw1 & 0xFE40u) == 0xE840u) {
            if ((hw1 & 0xFFF0u) == 0xE8D0u && (hw2 & 0xFFE0u) == 0xF000u) {
                r.cycles = 2u; r.branch = M4_BR_ALWAYS;          /* TBB / TBH */
            } else if ((hw1 & 0x0120u) != 0u) {
                r.cycles = 3u;                                   /* LDRD / STRD */
                r.literal = (hw1 & 0x0010u) && (hw1 & 0xFu) == 0xFu;
            } else {
                r.cycles = 2u;                                   /* LDREX / STREX */
            }
        } else if ((hw1 & 0xFE00u) == 0xF800u) {                 /* LDR/STR single (.W) */
            r.ldst_single = 1;
            r.literal = (hw1 & 0x0010u) && (hw1 & 0xFu) == 0xFu;
            if ((hw1 & 0x0070u) == 0x0050u && (hw2 & 0xF000u) == 0xF000u)
                r.branch = M4_BR_ALWAYS;                         /* LDR pc, [..] */
            r.cycles = prev_ldst ? 1u : 2u;
        } else if ((hw1 & 0xFFF0u) == 0xFB90u || (hw1 & 0xFFF0u) == 0xFBB0u) {
            r.cycles = 12u;                                      /* SDIV / UDIV */
        } else if ((hw1 & 0xF800u) == 0xF000u && (hw2 & 0x8000u)) {
            if (hw2 & 0x5000u) r.branch = M4_BR_ALWAYS;          /* B.W, BL */
            else if ((hw1 & 0x0380u) != 0x0380u) r.branch = M4_BR_COND;   /* B<cond>.W */
            /* else MSR/MRS/hints/barriers: 1 */
        } else if ((hw1 & 0xFE00u) == 0xEC00u && (hw2 & 0x0E00u) == 0x0A00u) {
            /* Coprocessor 10/11: the FPU's loads, stores and 64-bit moves. */
            if ((hw1 & 0xFFE0u) == 0xEC40u) {
                r.cycles = 2u;                                   /* VMOV 2 core <-> FP */
            } else if ((hw1 & 0xFF20u) == 0xED00u) {
                r.cycles = 2u;                                   /* VLDR / VSTR */
                r.literal = (hw1 & 0x0010u) && (hw1 & 0xFu) == 0xFu;
            } else {
                r.cycles = 1u + (hw2 & 0xFFu);                   /* VLDM/VSTM/VPUSH/VPOP */
            }
        } else if ((hw1 & 0xFF00u) == 0xEE00u && (hw2 & 0x0E10u) == 0x0A00u) {
            unsigned opc1 = hw1 & 0x00B0u;                       /* bits 7, 5, 4 (D masked) */
            if (opc1 == 0x00u || opc1 == 0x10u || opc1 == 0x90u || opc1 == 0xA0u)
                r.cycles = 3u;                                   /* multiply-accumulate */
            else if (opc1 == 0x80u)
                r.cycles = 14u;                                  /* VDIV */
            else if (opc1 == 0xB0u && (hw1 & 0xFu) == 0x1u && ((hw2 >> 6) & 3u) == 3u)
                r.cycles = 14u;                                  /* VSQRT */
        }
    }
    return r;
}
#endif
