/* Hand-derivable kernels for the plugin's Cortex-M4 cycle model (m4_cycles.h), checked
 * by tests/py/test_qemu_plugin.py against sums written out from the TRM's table. Each
 * kernel is plain assembly between the markers bc_mark_<k>_begin / _end (each a lone
 * `bx lr`), so a region is: the begin marker's return (1 + P), the kernel, the call of
 * the end marker (1 + P); `empty` measures that frame, which the test subtracts. Every
 * kernel runs twice (the second run executes blocks already translated). `outer` holds
 * a `hold` region, which the plugin takes out of it. No libc. */

#define BC_KERNEL_MARKS(k) \
    ".thumb_func\n .global bc_mark_" #k "_begin\n .type bc_mark_" #k "_begin, %function\n" \
    "bc_mark_" #k "_begin: bx lr\n" \
    ".thumb_func\n .global bc_mark_" #k "_end\n .type bc_mark_" #k "_end, %function\n" \
    "bc_mark_" #k "_end: bx lr\n"
#define BC_KERNEL(k, setup, body) \
    BC_KERNEL_MARKS(k) \
    ".thumb_func\n .global k_" #k "\n .type k_" #k ", %function\n" \
    "k_" #k ":\n push {r4-r11, lr}\n vpush {s16-s23}\n sub sp, #8\n" \
    " movs r0, #0\n str r0, [sp]\n str r0, [sp, #4]\n" setup "\n" \
    " bl bc_mark_" #k "_begin\n" body "\n bl bc_mark_" #k "_end\n" \
    " add sp, #8\n vpop {s16-s23}\n pop {r4-r11, pc}\n .ltorg\n"
#define FP_SETUP " vmov.f32 s1, #2.0\n vmov.f32 s2, #0.5\n vmov.f32 s0, #1.0"

__asm__(
    ".syntax unified\n .thumb\n .text\n"
    BC_KERNEL(empty, "", "")
    BC_KERNEL(alu, "", ".rept 64\n adds r0, r0, #1\n .endr")
    BC_KERNEL(ldr, "", ".rept 32\n ldr r1, [sp]\n .endr")
    BC_KERNEL(ldr_alu, "", ".rept 32\n ldr r1, [sp]\n adds r0, r0, #1\n .endr")
    BC_KERNEL(ldm, "", ".rept 4\n push {r4-r11}\n pop {r4-r11}\n .endr")
    BC_KERNEL(loop, "", " movs r0, #16\n 1: subs r0, r0, #1\n bne 1b")
    BC_KERNEL(call, "", ".rept 4\n bl k_leaf\n .endr")
    BC_KERNEL(mul, " movs r1, #3\n movs r2, #5",
              ".rept 8\n muls r0, r1, r0\n mla r0, r1, r2, r0\n .endr")
    BC_KERNEL(div, " movs r1, #3\n movs r0, #200", ".rept 4\n sdiv r0, r0, r1\n .endr")
    BC_KERNEL(vadd, FP_SETUP, ".rept 16\n vadd.f32 s0, s0, s1\n .endr")
    BC_KERNEL(vmla, FP_SETUP, ".rept 16\n vmla.f32 s0, s1, s2\n .endr")
    BC_KERNEL(vfma, FP_SETUP, ".rept 8\n vfma.f32 s0, s1, s2\n .endr")
    BC_KERNEL(vdiv, FP_SETUP, ".rept 8\n vdiv.f32 s0, s0, s1\n .endr")
    BC_KERNEL(vsqrt, FP_SETUP, ".rept 8\n vsqrt.f32 s3, s1\n .endr")
    BC_KERNEL(vldr, "", ".rept 8\n vldr s4, [sp]\n .endr")
    BC_KERNEL(vpush, "", ".rept 2\n vpush {s16-s23}\n vpop {s16-s23}\n .endr")
    BC_KERNEL(literal, "", ".rept 8\n ldr r0, =0x12345678\n .endr")
    BC_KERNEL_MARKS(hold)
    BC_KERNEL(outer, "", ".rept 16\n adds r0, r0, #1\n .endr\n bl bc_mark_hold_begin\n"
              ".rept 64\n adds r0, r0, #1\n .endr\n bl bc_mark_hold_end\n"
              ".rept 16\n adds r0, r0, #1\n .endr")
    ".thumb_func\n .type k_leaf, %function\n k_leaf: bx lr\n"
);

void k_empty(void), k_alu(void), k_ldr(void), k_ldr_alu(void), k_ldm(void), k_loop(void),
    k_call(void), k_mul(void), k_div(void), k_vadd(void), k_vmla(void), k_vfma(void),
    k_vdiv(void), k_vsqrt(void), k_vldr(void), k_vpush(void), k_literal(void), k_outer(void);

int main(void) {
    static void (*const kernels[])(void) = {
        k_empty, k_alu, k_ldr, k_ldr_alu, k_ldm, k_loop, k_call, k_mul, k_div, k_vadd,
        k_vmla, k_vfma, k_vdiv, k_vsqrt, k_vldr, k_vpush, k_literal, k_outer };
    unsigned i, rep;
    for (rep = 0; rep < 2; rep++)
        for (i = 0; i < sizeof kernels / sizeof kernels[0]; i++) kernels[i]();
    return 0;
}
