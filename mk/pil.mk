# Processor-in-the-loop (docs/pil.md): the controller on the emulated Cortex-M4F (QEMU
# mps2-an386, float32), SysTick ISR + background MPC, the MIT CAN protocol as SLCAN lines
# over UART0 to the bench (sim_bridge/pil.py, python-can `slcan` over socket://).
#
#   make pil        RIST run 0, the compressed HVT of the CAN HIL test and a 10 N s push,
#                   each in lock-step under -icount; build/pil/<run>/run.json (with the
#                   "pil" object: firmware self-timing, deadline misses) and a summary in
#                   build/pil/run.json
#   make test-pil   tests/py/test_pil.py (a short PIL RIST run, the preemption test)

PIL_ELF  := $(CROSS)/pil-an386/bc_pil.elf
PIL_SRCS := firmware/board/pil_main.c firmware/board/bc_slcan.c \
            firmware/hal/cortexm/bc_uart_cmsdk.c $(BOARD_SRCS)
PIL_OBJS  = $(call cross_objs,m4f-f32,$(PIL_SRCS))
-include $(patsubst %.o,%.d,$(call cross_objs,m4f-f32,$(PIL_SRCS)))

$(PIL_ELF): $(PIL_OBJS) $(CROSS)/m4f-f32/libbc.a firmware/board/mps2.ld \
    firmware/board/cortexm_sections.ld
	@mkdir -p $(@D)
	$(ARM_CC) $(call cross_cpu,m4f-f32) $(CROSS_LDFLAGS) --specs=nano.specs -T mps2.ld \
	  -Wl,-Map=$(@:.elf=.map) $(PIL_OBJS) $(CROSS)/m4f-f32/libbc.a -lm -o $@
	$(ARM_SIZE) $@

.PHONY: pil-image
pil-image: $(PIL_ELF)

# ---- preemption test of the split form (tests/preempt/preempt_mpc.c): the interrupt at
# every instruction of bc_ctrl_mpc_step, on the host (x86-64 Linux single-step
# injector), both precisions, against the core of this tree or PREEMPT_CORE=DIR (for
# example an older commit's firmware/core, to see the race the test is there for).
PREEMPT_CORE ?= $(CORE_DIR)
PREEMPT_SRCS  = $(wildcard $(PREEMPT_CORE)/*.c)
$(BUILD)/preempt/%/preempt_mpc: tests/preempt/preempt_mpc.c $(PREEMPT_SRCS) \
    $(wildcard $(PREEMPT_CORE)/*.h)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -Wall -Wextra -Werror $(PREC_$*) $(BC_DEFS) -I$(PREEMPT_CORE) \
	  $< $(PREEMPT_SRCS) -o $@ -lm

.PHONY: test-preempt
test-preempt: $(BUILD)/preempt/float/preempt_mpc $(BUILD)/preempt/double/preempt_mpc
	@for p in float double; do \
	  $(BUILD)/preempt/$$p/preempt_mpc; rc=$$?; \
	  if [ $$rc -eq 77 ]; then echo "test-preempt: skipped ($$p)"; \
	  elif [ $$rc -ne 0 ]; then echo "test-preempt: FAILED ($$p)" >&2; exit 1; fi; done
	@echo "test-preempt: passed"

TEST_TARGETS += test-preempt
