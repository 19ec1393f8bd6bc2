# Top-level build. `make demo` runs the main job, `make test` passes the tests; each
# installs what it needs first (tools/setup.sh: apt packages and the repo's .venv).
# Feature areas add their targets in mk/*.mk and append to TEST_TARGETS.

SHELL   := /bin/bash
.DEFAULT_GOAL := all
ROOT    := $(CURDIR)
BUILD   := $(ROOT)/build
VENV    := $(ROOT)/.venv
PY      := $(VENV)/bin/python
SETUP_STAMP := $(BUILD)/.setup-done

CC      ?= gcc
CSTD    := -std=c99 -Wall -Wextra -Werror -Wdouble-promotion -Wshadow -Wundef
OPT     ?= -O2
CORE_DIR  := firmware/core
CORE_SRCS := $(wildcard $(CORE_DIR)/*.c) $(wildcard firmware/msg/*.c)
CORE_HDRS := $(wildcard $(CORE_DIR)/*.h) $(wildcard firmware/msg/*.h)
CORE_INC  := -I$(CORE_DIR) -Ifirmware/msg
# Compile-time maximum horizon; the run-time horizon is checked against it at init.
BC_DEFS   ?= -DBC_P_MAX=20
PREC_float  := -DBC_REAL_IS_FLOAT=1
PREC_double := -DBC_REAL_IS_FLOAT=0
SAN     := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer

TEST_TARGETS :=

.PHONY: all setup core test test-c test-py demo clean
all: core

setup: $(SETUP_STAMP)
$(SETUP_STAMP): tools/setup.sh pyproject.toml
	tools/setup.sh
	@mkdir -p $(BUILD) && touch $@

# ---- host core: shared libraries for the Python binding, one per precision ----
$(BUILD)/host/%/libbc.so: $(CORE_SRCS) $(CORE_HDRS) firmware/hal/host/bc_shim.c
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) $(OPT) -fPIC -shared $(PREC_$*) $(BC_DEFS) $(CORE_INC) -fstack-usage \
	  $(CORE_SRCS) firmware/hal/host/bc_shim.c -o $@ -lm

# Per-object build of the core (for the nm / no-recursion checks and stack usage).
$(BUILD)/obj/%/.done: $(CORE_SRCS) $(CORE_HDRS)
	@mkdir -p $(dir $@)
	for s in $(CORE_SRCS); do \
	  $(CC) $(CSTD) $(OPT) -c $(PREC_$*) $(BC_DEFS) $(CORE_INC) -fstack-usage \
	    -fcallgraph-info=su $$s -o $(dir $@)$$(basename $${s%.c}).o || exit 1; done
	touch $@

core: $(BUILD)/host/float/libbc.so $(BUILD)/host/double/libbc.so \
      $(BUILD)/obj/float/.done $(BUILD)/obj/double/.done

# ---- C unit tests on the host, under ASan + UBSan, both precisions ----
TEST_C_SRCS := $(wildcard tests/c/*.c)
$(BUILD)/host/%/bc_tests: $(CORE_SRCS) $(CORE_HDRS) $(TEST_C_SRCS) $(wildcard tests/c/*.h)
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) -O1 -g $(SAN) $(PREC_$*) $(BC_DEFS) $(CORE_INC) -Itests/c \
	  $(CORE_SRCS) $(TEST_C_SRCS) -o $@ -lm

test-c: $(BUILD)/host/float/bc_tests $(BUILD)/host/double/bc_tests
	$(BUILD)/host/double/bc_tests
	$(BUILD)/host/float/bc_tests

test-core-objs: $(BUILD)/obj/float/.done $(BUILD)/obj/double/.done setup
	$(PY) tools/check_core_objects.py $(BUILD)/obj/float $(BUILD)/obj/double

# Python suites run by test-py; the feature areas run their own suites from mk/*.mk.
PY_TESTS := test_ci test_mismatch test_baselines test_plant test_scenario test_core_ref \
            test_bad_input test_qemu_plugin test_physical_limit test_criteria test_packaging \
            test_binding
test-py: setup core
	$(PY) -m pytest -q $(addprefix tests/py/,$(addsuffix .py,$(PY_TESTS)))

-include mk/*.mk

test: setup test-c test-core-objs test-py $(TEST_TARGETS)
	@echo "make test: all passed"

clean:
	rm -rf $(BUILD)
