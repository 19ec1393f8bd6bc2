/* Peer images on QEMU mps2-an386 (tools/peers/m4f_main.c): the map of
 * firmware/board/mps2.ld, with the sections of firmware/board/cortexm_sections.ld and
 * symbols for the C++ constructor table (TinyMPC's generated data), which the
 * firmware's images do not need. */
MEMORY
{
    FLASH (rx)  : ORIGIN = 0x00000000, LENGTH = 4M
    RAM   (rwx) : ORIGIN = 0x20000000, LENGTH = 4M
}
BC_STACK_SIZE = 64K;
ENTRY(Reset_Handler)

SECTIONS
{
    .isr_vector : ALIGN(4) { KEEP(*(.isr_vector)) } > FLASH
    .text : ALIGN(4) {
        *(.text .text.* .gnu.linkonce.t.*)
        KEEP(*(.init))
        KEEP(*(.fini))
        *(.rodata .rodata.* .gnu.linkonce.r.*)
        . = ALIGN(4);
    } > FLASH
    .ARM.extab : { *(.ARM.extab* .gnu.linkonce.armextab.*) } > FLASH
    .ARM.exidx : { *(.ARM.exidx* .gnu.linkonce.armexidx.*) } > FLASH
    .init_array : ALIGN(4) {
        __peer_init_array_start = .;
        KEEP(*(SORT(.init_array.*))) KEEP(*(.init_array*))
        __peer_init_array_end = .;
    } > FLASH
    .data : ALIGN(4) {
        __data_start = .;
        *(.data .data.* .gnu.linkonce.d.*)
        . = ALIGN(4);
        __data_end = .;
    } > RAM AT > FLASH
    __data_load = LOADADDR(.data);
    .bss (NOLOAD) : ALIGN(4) {
        __bss_start = .;
        *(.bss .bss.* .gnu.linkonce.b.*)
        *(COMMON)
        . = ALIGN(8);
        __bss_end = .;
    } > RAM
    __ram_start = ORIGIN(RAM);
    end = __bss_end;
    __stack_top = ORIGIN(RAM) + LENGTH(RAM);
    __stack_bottom = __stack_top - BC_STACK_SIZE;
    __heap_end = __stack_bottom;
    ASSERT(end <= __stack_bottom, "RAM overflow")
}
