# Cortex-M cross builds, QEMU test runs, the no-heap proof and the instruction-count plugin.
#
#   make cross          core (firmware/core + firmware/msg) as libbc.a for each CROSS_TARGET
#   make test-cortexm   C unit tests on QEMU: mps2-an386 (M4F float32), mps2-an500 (M7
#                       float64), netduinoplus2 (STM32F405, float32)
#   make check-noheap   M4F image linked with every newlib allocator wrapped and undefined
#   make qemu-plugin    tools/qemu_plugin/insn_count.c as a host shared object
#   make plugin-selftest   plugin + the small marker program its pytest cross-check runs
#
# Outputs go to build/cross/<target>/ (targets: m4f-f32, m7-f64, m7-f32).

ARM_CC      ?= arm-none-eabi-gcc
ARM_AR      ?= arm-none-eabi-ar
ARM_SIZE    ?= arm-none-eabi-size
QEMU_ARM    ?= qemu-system-arm
QEMU_TIMEOUT ?= 300
CROSS       := $(BUILD)/cross
cross_comma := ,
cross_space := $(cross_comma:,=) $(cross_comma:,=)

CROSS_TARGETS  := m4f-f32 m7-f64 m7-f32
CROSS_CPU_m4f  := -mthumb -mcpu=cortex-m4 -mfpu=fpv4-sp-d16 -mfloat-abi=hard
CROSS_CPU_m7   := -mthumb -mcpu=cortex-m7 -mfpu=fpv5-d16 -mfloat-abi=hard
CROSS_PREC_f32 := $(PREC_float)
CROSS_PREC_f64 := $(PREC_double)
CROSS_CFLAGS   := -std=c99 -Wall -Wextra -Werror -Wdouble-promotion -Os -fno-math-errno \
  -ffunction-sections -fdata-sections -fstack-usage -fcallgraph-info=su -g -MMD -MP
# Core objects see only the core's headers; board, HAL and test code see everything.
CROSS_INC_ALL  := -Ifirmware/hal/cortexm -Ifirmware/board $(CORE_INC) -Itests/c

cross_cpu   = $(CROSS_CPU_$(word 1,$(subst -, ,$1)))
cross_flags = $(call cross_cpu,$1) $(CROSS_PREC_$(word 2,$(subst -, ,$1))) $(BC_DEFS)
cross_objs  = $(patsubst %.c,$(CROSS)/$1/obj/%.o,$2)

BOARD_SRCS  := firmware/board/bc_startup.c firmware/board/bc_stack.c \
               firmware/hal/cortexm/bc_semihost.c firmware/hal/cortexm/bc_marks.c
NEWLIB_SRCS := firmware/board/bc_board_newlib.c
# Image link: own start-up code (-nostartfiles) and linker script; the INCLUDE of
# cortexm_sections.ld is found through -L.
CROSS_LDFLAGS := -nostartfiles -Lfirmware/board -Wl,--gc-sections
TEST_LDFLAGS  := --specs=nano.specs --specs=rdimon.specs -u _printf_float

# Boards for the unit tests: cross target, linker script, QEMU machine.
CM_BOARDS               := an386 an500 stm32f405
CM_TARGET_an386         := m4f-f32
CM_LD_an386             := mps2.ld
CM_MACHINE_an386        := mps2-an386
CM_TARGET_an500         := m7-f64
CM_LD_an500             := mps2.ld
CM_MACHINE_an500        := mps2-an500
CM_TARGET_stm32f405     := m4f-f32
CM_LD_stm32f405         := stm32f405.ld
CM_MACHINE_stm32f405    := netduinoplus2

QEMU_CM_ARGS := -nographic -monitor none -serial none \
  -semihosting-config enable=on,target=native

.PHONY: cross test-cortexm check-noheap qemu-plugin plugin-selftest cross-toolchain \
        $(addprefix test-cortexm-,$(CM_BOARDS))

# Installs the cross toolchain and QEMU (tools/setup.sh) when they are missing.
cross-toolchain:
	@command -v $(ARM_CC) >/dev/null 2>&1 && command -v $(QEMU_ARM) >/dev/null 2>&1 \
	  || tools/setup.sh
	@command -v $(ARM_CC) >/dev/null 2>&1 || { echo "cross: $(ARM_CC) not found" >&2; exit 1; }

define CROSS_TARGET_RULES
$(CROSS)/$1/obj/firmware/core/%.o: firmware/core/%.c | cross-toolchain
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(CROSS_CFLAGS) $$(call cross_flags,$1) $$(CORE_INC) -c $$< -o $$@
$(CROSS)/$1/obj/firmware/msg/%.o: firmware/msg/%.c | cross-toolchain
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(CROSS_CFLAGS) $$(call cross_flags,$1) $$(CORE_INC) -c $$< -o $$@
$(CROSS)/$1/obj/%.o: %.c | cross-toolchain
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(CROSS_CFLAGS) $$(call cross_flags,$1) $$(CROSS_EXTRA) $$(CROSS_INC_ALL) -c $$< -o $$@
$(CROSS)/$1/libbc.a: $$(call cross_objs,$1,$$(CORE_SRCS))
	@rm -f $$@
	$$(ARM_AR) rcs $$@ $$^
-include $$(patsubst %.o,%.d,$$(call cross_objs,$1,$$(CORE_SRCS) $$(BOARD_SRCS) \
  $$(NEWLIB_SRCS) $$(TEST_C_SRCS) firmware/board/bc_noheap_main.c tools/qemu_plugin/selftest.c))
endef
$(foreach t,$(CROSS_TARGETS),$(eval $(call CROSS_TARGET_RULES,$t)))

cross: $(foreach t,$(CROSS_TARGETS),$(CROSS)/$t/libbc.a)
	@for t in $(CROSS_TARGETS); do echo "== $$t: $(CROSS)/$$t/libbc.a"; \
	  $(ARM_SIZE) -t $(CROSS)/$$t/libbc.a | tail -n 1; done

# ---- C unit tests under QEMU ----
define CM_BOARD_RULES
$(CROSS)/test-$1/bc_tests.elf: $$(call cross_objs,$$(CM_TARGET_$1),$$(TEST_C_SRCS) \
    $$(BOARD_SRCS) $$(NEWLIB_SRCS)) $(CROSS)/$$(CM_TARGET_$1)/libbc.a \
    firmware/board/$$(CM_LD_$1) firmware/board/cortexm_sections.ld
	@mkdir -p $$(@D)
	$$(ARM_CC) $$(call cross_cpu,$$(CM_TARGET_$1)) $$(CROSS_LDFLAGS) $$(TEST_LDFLAGS) \
	  -T $$(CM_LD_$1) -Wl,-Map=$$(@:.elf=.map) \
	  $$(call cross_objs,$$(CM_TARGET_$1),$$(TEST_C_SRCS) $$(BOARD_SRCS) $$(NEWLIB_SRCS)) \
	  $(CROSS)/$$(CM_TARGET_$1)/libbc.a -lm -o $$@
	$$(ARM_SIZE) $$@

test-cortexm-$1: $(CROSS)/test-$1/bc_tests.elf
	@echo "== test-cortexm: $$(CM_MACHINE_$1) ($$(CM_TARGET_$1))"
	@timeout $$(QEMU_TIMEOUT) $$(QEMU_ARM) -M $$(CM_MACHINE_$1) $$(QEMU_CM_ARGS) -kernel $$< \
	  ; rc=$$$$?; if [ $$$$rc -ne 0 ]; then \
	  echo "test-cortexm-$1: FAILED, exit status $$$$rc" \
	    "(1 = test failures, 124 = timeout, 239 = stack overflow, 240-255 = fault)" >&2; \
	  exit 1; fi
endef
$(foreach b,$(CM_BOARDS),$(eval $(call CM_BOARD_RULES,$b)))

test-cortexm: $(addprefix test-cortexm-,$(CM_BOARDS))
	@echo "test-cortexm: all passed"

# ---- no-heap proof: every allocator of newlib wrapped, no wrapper defined ----
NOHEAP_WRAP := malloc free calloc realloc reallocf reallocarray memalign aligned_alloc \
  posix_memalign valloc pvalloc cfree malloc_trim malloc_usable_size _malloc_r _free_r \
  _calloc_r _realloc_r _reallocf_r _memalign_r _valloc_r _pvalloc_r _cfree_r \
  _malloc_trim_r _malloc_usable_size_r _Balloc sbrk _sbrk _sbrk_r
NOHEAP_T   := m4f-f32
NOHEAP_ELF := $(CROSS)/noheap-an386/bc_noheap.elf
NOHEAP_OBJS = $(call cross_objs,$(NOHEAP_T),firmware/board/bc_noheap_main.c $(BOARD_SRCS))
# The controller's API is exercised as soon as its implementation exists (the object is
# rebuilt when bc_ctrl.c appears, as it is then newer).
NOHEAP_CTRL_SRC := $(wildcard firmware/core/bc_ctrl.c)
$(call cross_objs,$(NOHEAP_T),firmware/board/bc_noheap_main.c): $(NOHEAP_CTRL_SRC)
$(call cross_objs,$(NOHEAP_T),firmware/board/bc_noheap_main.c): \
  CROSS_EXTRA := $(if $(NOHEAP_CTRL_SRC),-DBC_NOHEAP_CTRL=1)
NOHEAP_CANARY = $(call cross_objs,$(NOHEAP_T),firmware/board/bc_noheap_canary.c)
NOHEAP_LIBC ?= --specs=nano.specs
# No --gc-sections: every function of the core stays in, so every reference is checked.
noheap_link = $(ARM_CC) $(call cross_cpu,$(NOHEAP_T)) $(NOHEAP_LIBC) -nostartfiles \
  -Lfirmware/board -T mps2.ld \
  -Wl,$(subst $(cross_space),$(cross_comma),$(addprefix --wrap=,$(NOHEAP_WRAP))) \
  $1 -Wl,--whole-archive $(CROSS)/$(NOHEAP_T)/libbc.a -Wl,--no-whole-archive -lm -o $2
$(NOHEAP_ELF): $(NOHEAP_OBJS) $(CROSS)/$(NOHEAP_T)/libbc.a firmware/board/mps2.ld \
    firmware/board/cortexm_sections.ld
	@mkdir -p $(@D)
	$(call noheap_link,$(NOHEAP_OBJS) -Wl$(cross_comma)-Map=$(@:.elf=.map),$@)
	$(ARM_SIZE) $@

check-noheap: $(NOHEAP_ELF) $(NOHEAP_CANARY)
	@if $(call noheap_link,$(NOHEAP_OBJS) $(NOHEAP_CANARY),$(<D)/canary.elf) \
	  2>$(<D)/canary.log; then \
	  echo "check-noheap: the canary that calls malloc linked; the check is broken" >&2; \
	  exit 1; fi; grep -q "__wrap_malloc" $(<D)/canary.log \
	  || { cat $(<D)/canary.log >&2; exit 1; }
	@timeout $(QEMU_TIMEOUT) $(QEMU_ARM) -M mps2-an386 $(QEMU_CM_ARGS) -kernel $< \
	  || { echo "check-noheap: image failed to run" >&2; exit 1; }
	@echo "check-noheap: no allocator referenced ($(words $(NOHEAP_WRAP)) symbols wrapped;" \
	  "the malloc canary fails to link as it should); image ran OK"

# ---- QEMU TCG instruction-count plugin (host) ----
QEMU_PLUGIN := $(CROSS)/tools/libinsn_count.so
$(QEMU_PLUGIN): tools/qemu_plugin/insn_count.c tools/qemu_plugin/qemu_plugin_v1.h \
    tools/qemu_plugin/m4_cycles.h
	@mkdir -p $(@D)
	$(CC) -std=c11 -D_GNU_SOURCE -O2 -Wall -Wextra -Werror -fvisibility=hidden -shared -fPIC \
	  $< -o $@
qemu-plugin: $(QEMU_PLUGIN)

PLUGIN_SELFTEST := $(CROSS)/m4f-f32/plugin_selftest.elf
PLUGIN_SELFTEST_OBJS = $(call cross_objs,m4f-f32,tools/qemu_plugin/selftest.c $(BOARD_SRCS))
$(PLUGIN_SELFTEST): $(PLUGIN_SELFTEST_OBJS) firmware/board/mps2.ld \
    firmware/board/cortexm_sections.ld
	$(ARM_CC) $(call cross_cpu,m4f-f32) $(CROSS_LDFLAGS) --specs=nano.specs -T mps2.ld \
	  $(PLUGIN_SELFTEST_OBJS) -o $@
plugin-selftest: $(QEMU_PLUGIN) $(PLUGIN_SELFTEST)

# The pytest cross-check of the plugin runs make itself; building first here keeps a
# parallel `make test` from compiling the same objects twice at once.
test-py: plugin-selftest

TEST_TARGETS += test-cortexm check-noheap
