# Worst-case tick on the Cortex-M targets (SPEC section 10), under QEMU with the TCG
# instruction-count plugin (tools/qemu_plugin/insn_count.c).
#
#   make wcet             full corpus (tools/wcet/record_corpus.py, about 4500 ticks),
#                         replayed on mps2-an386 (M4F float32) and mps2-an500 (M7 float64);
#                         writes build/wcet/report.json, prints the table, and fails when
#                         a budget of budgets/wcet_budgets.json is broken
#   make wcet-quick       the same pipeline on a 200-tick corpus, budgets not enforced
#   make test-wcet-quick  wcet-quick plus the checks of tests/py/test_wcet.py
#
# The core is built again here with -DBC_WCET_MARKS (region markers); sizes and RAM are
# taken from the production objects of `make cross` (no markers).

WCET_TARGETS        := m4f-f32 m7-f64
WCET_MACHINE_m4f-f32 := mps2-an386
WCET_MACHINE_m7-f64  := mps2-an500
WCET_OBJ     := $(BUILD)/wcet-obj
WCET_BUDGETS := budgets/wcet_budgets.json
WCET_TOOLS   := tools/wcet/wcet.py tools/wcet/qemu_insn.py
WCET_BOARD_SRCS := firmware/board/bc_startup.c firmware/board/bc_stack.c \
                   firmware/hal/cortexm/bc_semihost.c firmware/hal/cortexm/bc_marks.c
WCET_QEMU_TIMEOUT ?= 1800

.PHONY: wcet wcet-quick test-wcet-quick

# Marked objects, one set per target, shared by both corpora.
define WCET_TARGET_RULES
$(WCET_OBJ)/$1/firmware/core/%.o: firmware/core/%.c | cross-toolchain
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(CROSS_CFLAGS) $$(call cross_flags,$1) -DBC_WCET_MARKS $$(CORE_INC) -c $$< -o $$@
$(WCET_OBJ)/$1/%.o: %.c | cross-toolchain
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(CROSS_CFLAGS) $$(call cross_flags,$1) -DBC_WCET_MARKS $$(CROSS_INC_ALL) \
	  -c $$< -o $$@
-include $$(wildcard $(WCET_OBJ)/$1/firmware/*/*.d $(WCET_OBJ)/$1/firmware/hal/*/*.d)
endef
$(foreach t,$(WCET_TARGETS),$(eval $(call WCET_TARGET_RULES,$t)))

wcet_core_objs  = $(patsubst %.c,$(WCET_OBJ)/$1/%.o,$(wildcard firmware/core/*.c))
wcet_board_objs = $(patsubst %.c,$(WCET_OBJ)/$1/%.o,$(WCET_BOARD_SRCS))

# Replay image of corpus $1 for target $2.
define WCET_IMAGE_RULES
$(BUILD)/$1/$2/wcet_main.o: firmware/board/wcet_main.c $(BUILD)/$1/corpus.h $(CORE_HDRS) \
    $(wildcard firmware/board/*.h firmware/hal/cortexm/*.h) | cross-toolchain
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(CROSS_CFLAGS) $$(call cross_flags,$2) -DBC_WCET_MARKS $$(CROSS_INC_ALL) \
	  -I$(BUILD)/$1 -c $$< -o $$@
$(BUILD)/$1/$2/wcet.elf: $(BUILD)/$1/$2/wcet_main.o $$(call wcet_core_objs,$2) \
    $$(call wcet_board_objs,$2) firmware/board/mps2.ld firmware/board/cortexm_sections.ld
	$$(ARM_CC) $$(call cross_cpu,$2) $$(CROSS_LDFLAGS) --specs=nano.specs -T mps2.ld \
	  -Wl,-Map=$$(@:.elf=.map) $$(filter %.o,$$^) -lm -o $$@
endef

# Per corpus $1 (wcet, wcet-quick; $2: generator options): corpus, images, report.
# The report is written whatever the budgets say; `make wcet` then enforces them.
define WCET_CORPUS_RULES
$(BUILD)/$1/corpus.h: tools/wcet/record_corpus.py models/tpm.xml sim_bridge/core.py \
    $(BUILD)/host/double/libbc.so $(BUILD)/host/float/libbc.so | setup
	@mkdir -p $$(@D)
	$(PY) tools/wcet/record_corpus.py --out $$(@D) $2
$(BUILD)/$1/corpus.json: $(BUILD)/$1/corpus.h
$(foreach t,$(WCET_TARGETS),$(eval $(call WCET_IMAGE_RULES,$1,$t)))
$(BUILD)/$1/report.json: $(foreach t,$(WCET_TARGETS),$(BUILD)/$1/$t/wcet.elf) \
    $(BUILD)/$1/corpus.json $(QEMU_PLUGIN) $(WCET_TOOLS) $(WCET_BUDGETS) \
    $(foreach t,$(WCET_TARGETS),$(CROSS)/$t/libbc.a) | setup
	$(PY) tools/wcet/wcet.py --corpus $(BUILD)/$1 --plugin $(QEMU_PLUGIN) \
	  --budgets $(WCET_BUDGETS) --timeout $(WCET_QEMU_TIMEOUT) --no-enforce --quiet \
	  $(foreach t,$(WCET_TARGETS),--target \
	    $t:$(WCET_MACHINE_$t):$(BUILD)/$1/$t/wcet.elf:$(WCET_OBJ)/$t:$(CROSS)/$t/obj) \
	  --out $$@
endef
$(eval $(call WCET_CORPUS_RULES,wcet,))
$(eval $(call WCET_CORPUS_RULES,wcet-quick,--quick))

# The full run always re-reads the report (a broken budget must fail every time).
wcet: $(BUILD)/wcet/report.json
	$(PY) tools/wcet/wcet.py --check $< --budgets $(WCET_BUDGETS)

wcet-quick: $(BUILD)/wcet-quick/report.json
	$(PY) tools/wcet/wcet.py --check $< --budgets $(WCET_BUDGETS) --no-enforce

test-wcet-quick: wcet-quick setup
	$(PY) -m pytest -q tests/py/test_wcet.py

TEST_TARGETS += test-wcet-quick
