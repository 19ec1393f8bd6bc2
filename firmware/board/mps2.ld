/* QEMU mps2-an386 (Cortex-M4F) and mps2-an500 (Cortex-M7): 4 MiB at 0x0, 4 MiB RAM. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
BC_STACK_SIZE = 64K;
INCLUDE cortexm_sections.ld
