# Processor-in-the-loop (docs/pil.md): the controller on the emulated Cortex-M4F (QEMU
# mps2-an386, float32), SysTick ISR + background MPC, the MIT CAN protocol as SLCAN lines
# over UART0 to the bench (sim_bridge/pil.py, python-can `slcan` over socket://).
#
#   make pil        RIST run 0, the compressed HVT of the CAN HIL test and a 10 N s push,
#                   each in lock-step under -icount; build/pil/<run>/run.json (with the
#                   "pil" object: firmware self-timing, deadline misses) and a summary in
#                   build/pil/run.json
#   make test-pil   tests/py/test_pil.py (a short PIL RIST run, the preemption test)

# The core is the one of make wcet (-DBC_WCET_MARKS, its rules in wcet.mk: the plugin's
# regions; 8 empty calls per tick), the board part the cross build's objects.
PIL_ELF  := $(CROSS)/pil-an386/bc_pil.elf
PIL_SRCS := firmware/board/pil_main.c firmware/board/bc_slcan.c \
            firmware/hal/cortexm/bc_uart_cmsdk.c $(BOARD_SRCS)
PIL_OBJS  = $(call cross_objs,m4f-f32,$(PIL_SRCS))
PIL_CORE_OBJS := $(patsubst %.c,$(BUILD)/wcet-obj/m4f-f32/%.o,$(CORE_SRCS))
-include $(patsubst %.o,%.d,$(call cross_objs,m4f-f32,$(PIL_SRCS)))

$(PIL_ELF): $(PIL_OBJS) $(PIL_CORE_OBJS) firmware/board/mps2.ld \
    firmware/board/cortexm_sections.ld
	@mkdir -p $(@D)
	$(ARM_CC) $(call cross_cpu,m4f-f32) $(CROSS_LDFLAGS) --specs=nano.specs -T mps2.ld \
	  -Wl,-Map=$(@:.elf=.map) $(PIL_OBJS) $(PIL_CORE_OBJS) -lm -o $@
	$(ARM_SIZE) $@

.PHONY: pil-image
pil-image: $(PIL_ELF) $(QEMU_PLUGIN)

# ---- preemption test of the split form (tests/preempt/preempt_mpc.c): the interrupt at
# every instruction of bc_ctrl_mpc_step, on the host (x86-64 Linux single-step
# injector), both precisions, against the core of this tree or PREEMPT_CORE=DIR (for
# example an older commit's firmware/core, to see the race the test is there for).
PREEMPT_CORE ?= $(CORE_DIR)
PREEMPT_SRCS  = $(wildcard $(PREEMPT_CORE)/*.c)
# Another core builds apart (its files may be older than this tree's binaries).
PREEMPT_OUT  := $(BUILD)/preempt$(if $(filter $(CORE_DIR),$(PREEMPT_CORE)),,/$(subst /,_,$(PREEMPT_CORE)))
$(PREEMPT_OUT)/%/preempt_mpc: tests/preempt/preempt_mpc.c $(PREEMPT_SRCS) \
    $(wildcard $(PREEMPT_CORE)/*.h)
	@mkdir -p $(@D)
	$(CC) -std=c99 -O2 -Wall -Wextra -Werror $(PREC_$*) $(BC_DEFS) -I$(PREEMPT_CORE) \
	  $< $(PREEMPT_SRCS) -o $@ -lm

.PHONY: test-preempt
test-preempt: $(PREEMPT_OUT)/float/preempt_mpc $(PREEMPT_OUT)/double/preempt_mpc
	@for p in float double; do \
	  $(PREEMPT_OUT)/$$p/preempt_mpc; rc=$$?; \
	  if [ $$rc -eq 77 ]; then echo "test-preempt: skipped ($$p)"; \
	  elif [ $$rc -ne 0 ]; then echo "test-preempt: FAILED ($$p)" >&2; exit 1; fi; done
	@echo "test-preempt: passed"

TEST_TARGETS += test-preempt

# ---- make pil: three runs on the board, in lock-step (about 2 min here) ----
# The summary fails on a lock-step fault or a miss on the board's clock; then
# tools/wcet/wcet.py --check-pil holds every run to the split form's budgets in cycles
# (budgets/wcet_budgets.json "pil", SPEC 10), misses by the cycle model at 168 MHz included.
PIL_OUT := $(BUILD)/pil
pil_run = $(PY) -m sim_bridge run $1 --transport pil --out $(PIL_OUT)/$2 $3 | tail -n 1 \
  >$(PIL_OUT)/$2.json

# The compressed HVT of the CAN HIL test (tests/py/test_hil.py: HVT_COMPRESSED) and a
# 10 N s push (500 N for 0.02 s at the torso, push.toml's template).
$(PIL_OUT)/hvt_compressed.toml: mk/pil.mk
	@mkdir -p $(@D)
	printf '%s\n' 'kind = "hvt"' 'name = "hvt_compressed"' 'duration_s = 5.5' 'seed = 3' \
	  '[perturbation]' 'q_rad = 0.0' 'qd_rad_s = 0.0' '[reference]' \
	  'height = [[0.0, 0.9], [0.5, 0.8], [3.0, 1.0]]' >$@
$(PIL_OUT)/push10.toml: mk/pil.mk
	@mkdir -p $(@D)
	printf '%s\n' 'kind = "push"' 'name = "push_10ns"' 'duration_s = 5.0' 'seed = 5' \
	  '[[push]]' 't_s = 1.0' 'force_n = 500.0' 'duration_s = 0.02' 'body = "torso"' \
	  'direction = "+x"' >$@

.PHONY: pil test-pil
pil: setup core pil-image $(PIL_OUT)/hvt_compressed.toml $(PIL_OUT)/push10.toml
	$(call pil_run,tests/scenarios/rist.toml,rist,--seed 0)
	$(call pil_run,$(PIL_OUT)/hvt_compressed.toml,hvt)
	$(call pil_run,$(PIL_OUT)/push10.toml,push)
	$(PY) -m sim_bridge.pil summary $(PIL_OUT)/rist $(PIL_OUT)/hvt $(PIL_OUT)/push \
	  >$(PIL_OUT)/run.json
	$(PY) tools/wcet/wcet.py --check-pil $(PIL_OUT)/run.json --budgets $(WCET_BUDGETS)

# tests/py/test_pil.py: about 30 s here (1.5 s RIST on the board and its host emulation,
# two 0.3 s runs for determinism).
test-pil: setup core pil-image
	$(PY) -m pytest -q tests/py/test_pil.py

TEST_TARGETS += test-pil
