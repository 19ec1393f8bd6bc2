/* STM32F405 (QEMU netduinoplus2): 1 MiB flash at 0x08000000 (aliased at 0, where the
 * core fetches the vector table), 128 KiB SRAM at 0x20000000. The 64 KiB CCM RAM at
 * 0x10000000 is not used. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x08000000, LENGTH = 1M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 128K
}
BC_STACK_SIZE = 32K;
INCLUDE cortexm_sections.ld
