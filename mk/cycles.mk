# Cortex-M4 cycle model of the instruction-count plugin (tools/qemu_plugin/m4_cycles.h):
# the hand-derivable kernels that tests/py/test_qemu_plugin.py checks it on. Built with
# plugin-selftest (which that test runs).
CYCLE_KERNELS := $(CROSS)/m4f-f32/cycle_kernels.elf
CYCLE_KERNELS_OBJS = $(call cross_objs,m4f-f32,tools/qemu_plugin/cycle_kernels.c $(BOARD_SRCS))
$(CYCLE_KERNELS): $(CYCLE_KERNELS_OBJS) firmware/board/mps2.ld firmware/board/cortexm_sections.ld
	$(ARM_CC) $(call cross_cpu,m4f-f32) $(CROSS_LDFLAGS) --specs=nano.specs -T mps2.ld \
	  $(CYCLE_KERNELS_OBJS) -o $@
plugin-selftest: $(CYCLE_KERNELS)
