/* SysTick (ARMv7-M system timer) registers. With CLKSOURCE = processor clock, QEMU's
 * mps2-an386 counts it at 25 MHz: a reload of 24 999 is 1 ms of emulated time. */
#ifndef BC_SYSTICK_H
#define BC_SYSTICK_H
#include <stdint.h>

#define BC_SYST_CSR (*(volatile uint32_t *)0xE000E010u)  /* control and status */
#define BC_SYST_RVR (*(volatile uint32_t *)0xE000E014u)  /* reload value (24 bits) */
#define BC_SYST_CVR (*(volatile uint32_t *)0xE000E018u)  /* current value, counts down */
#define BC_SYST_CSR_ENABLE    0x1u
#define BC_SYST_CSR_TICKINT   0x2u
#define BC_SYST_CSR_CLKSOURCE 0x4u      /* 1: processor clock */
#define BC_SYST_CSR_COUNTFLAG 0x10000u  /* counted to 0 since the last read; read clears */
#endif
