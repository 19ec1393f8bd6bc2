/* Cortex-M start-up: vector table, reset handler, fault handlers. Shared by all boards;
 * the memory map comes from the board's linker script (symbols below). */
#include <stdint.h>
#include "bc_board.h"
#include "bc_semihost.h"

/* Linker-script symbols (addresses only). */
extern uint32_t __stack_top[], __ram_start[];
extern uint32_t __data_start[], __data_end[], __data_load[];
extern uint32_t __bss_start[], __bss_end[];

int main(void);
void Reset_Handler(void);
void bc_board_start(void) __attribute__((noreturn, used));
void bc_board_fault(const uint32_t *frame, uint32_t exc_return) __attribute__((noreturn, used));
void bc_fault_entry(void);
/* Images with a 1 kHz tick define it; elsewhere a SysTick is unexpected (a fault). */
void SysTick_Handler(void) __attribute__((weak, alias("bc_fault_entry")));

#define BC_N_IRQ 96  /* covers STM32F405 (82) and the MPS2 images */

typedef void (*bc_vector_t)(void);
__attribute__((section(".isr_vector"), used))
const bc_vector_t bc_vector_table[16 + BC_N_IRQ] = {
    [0] = (bc_vector_t)(uintptr_t)__stack_top,
    [1] = Reset_Handler,
    [2] = bc_fault_entry,                 /* NMI */
    [3] = bc_fault_entry,                 /* HardFault */
    [4] = bc_fault_entry,                 /* MemManage */
    [5] = bc_fault_entry,                 /* BusFault */
    [6] = bc_fault_entry,                 /* UsageFault */
    [11] = bc_fault_entry,                /* SVCall */
    [12] = bc_fault_entry,                /* DebugMonitor */
    [14] = bc_fault_entry,                /* PendSV */
    [15] = SysTick_Handler,               /* SysTick */
    [16 ... 16 + BC_N_IRQ - 1] = bc_fault_entry,  /* no interrupt is expected */
};

/* Naked so that no compiler-generated code (which may use FPU registers) runs before
 * CPACR grants CP10/CP11 full access. */
__attribute__((naked, noreturn)) void Reset_Handler(void) {
    __asm__ volatile(
        "ldr  r0, =0xE000ED88      \n"  /* SCB->CPACR */
        "ldr  r1, [r0]             \n"
        "orr  r1, r1, #(0xF << 20) \n"  /* CP10, CP11 = full access */
        "str  r1, [r0]             \n"
        "dsb                       \n"
        "isb                       \n"
        "ldr  r0, =__stack_top     \n"  /* also when entered by a debugger, not a reset */
        "mov  sp, r0               \n"
        "b    bc_board_start       \n"
        ".ltorg                    \n");
}

void bc_board_libc_init(void) __attribute__((weak));
void bc_board_libc_init(void) {}

void bc_board_exit(int code) __attribute__((weak, noreturn));
void bc_board_exit(int code) { bc_semihost_exit(code); }

void bc_board_start(void) {
    uint32_t *src = __data_load, *dst = __data_start;
    bc_board_stack_paint();
    while (dst < __data_end) {
        *dst++ = *src++;
    }
    for (dst = __bss_start; dst < __bss_end; dst++) {
        *dst = 0u;
    }
    bc_board_libc_init();
    bc_board_exit(main());
}

/* Common entry of every fault and unexpected exception: pick the stacked frame (MSP or
 * PSP from EXC_RETURN bit 2). The report runs below the frame on the current stack,
 * unless that is within 256 bytes of the stack bottom (likely an overflow): then MSP is
 * reset to the top, far from the frame, so the report still has room. */
__attribute__((naked)) void bc_fault_entry(void) {
    __asm__ volatile(
        "tst   lr, #4                     \n"
        "ite   eq                         \n"
        "mrseq r0, msp                    \n"
        "mrsne r0, psp                    \n"
        "mov   r1, lr                     \n"
        "mrs   r2, msp                    \n"
        "ldr   r3, =__stack_bottom + 256  \n"
        "cmp   r2, r3                     \n"
        "bhs   1f                         \n"
        "ldr   r2, =__stack_top           \n"
        "msr   msp, r2                    \n"
        "1:                               \n"
        "b     bc_board_fault             \n"
        ".ltorg                           \n");
}

#define BC_SCB_CFSR  (*(volatile const uint32_t *)0xE000ED28u)
#define BC_SCB_HFSR  (*(volatile const uint32_t *)0xE000ED2Cu)
#define BC_SCB_MMFAR (*(volatile const uint32_t *)0xE000ED34u)
#define BC_SCB_BFAR  (*(volatile const uint32_t *)0xE000ED38u)

void bc_board_fault(const uint32_t *frame, uint32_t exc_return) {
    uint32_t ipsr;
    int code;
    __asm__ volatile("mrs %0, ipsr" : "=r"(ipsr));
    ipsr &= 0x1FFu;
    code = BC_BOARD_EXIT_FAULT_BASE + (ipsr < 16u ? (int)ipsr : 0);
    bc_semihost_write0("\n*** FAULT: exception ");
    bc_semihost_write_dec(ipsr);
    bc_semihost_write0(" cfsr=");
    bc_semihost_write_hex(BC_SCB_CFSR);
    bc_semihost_write0(" hfsr=");
    bc_semihost_write_hex(BC_SCB_HFSR);
    bc_semihost_write0(" mmfar=");
    bc_semihost_write_hex(BC_SCB_MMFAR);
    bc_semihost_write0(" bfar=");
    bc_semihost_write_hex(BC_SCB_BFAR);
    bc_semihost_write0(" exc_return=");
    bc_semihost_write_hex(exc_return);
    /* The stacked frame is {r0-r3, r12, lr, pc, xpsr}; read it only if it lies in RAM. */
    if ((uintptr_t)frame >= (uintptr_t)__ram_start &&
        (uintptr_t)frame + 32u <= (uintptr_t)__stack_top) {
        bc_semihost_write0(" pc=");
        bc_semihost_write_hex(frame[6]);
        bc_semihost_write0(" lr=");
        bc_semihost_write_hex(frame[5]);
    }
    bc_semihost_write0("\n");
    bc_semihost_exit(code);
}
