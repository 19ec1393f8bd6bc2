# Wire formats (SPEC §7): LCM types generated at build time, CAN vectors, their tests.
#   lcm/tpm/*.lcm  --lcm-gen-->  build/lcmgen/c/tpm_*.{c,h}, build/lcmgen/python/tpm/
#   can/tpm.dbc    --tools/gen_can_vectors.py-->  tests/vectors/can_vectors.json,
#                                                 tests/c/can_vectors.h (both committed)
# Users of the generated LCM code: add -I$(LCMGEN_C_DIR), compile $(LCMGEN_C_SRCS),
# link $(LCM_LIBS); Python: put $(LCMGEN_PY_DIR) on sys.path and `import tpm`.

LCMGEN        := $(VENV)/bin/lcm-gen
LCM_DEFS      := $(sort $(wildcard lcm/tpm/*.lcm))
LCMGEN_DIR    := $(BUILD)/lcmgen
LCMGEN_C_DIR  := $(LCMGEN_DIR)/c
LCMGEN_PY_DIR := $(LCMGEN_DIR)/python
LCMGEN_STAMP  := $(LCMGEN_DIR)/.stamp
LCMGEN_C_SRCS := $(patsubst lcm/tpm/%.lcm,$(LCMGEN_C_DIR)/tpm_%.c,$(LCM_DEFS))
# Deferred (=): pkg-config only works after setup has installed liblcm-dev/libglib2.0-dev.
LCM_LIBS       = $(shell pkg-config --libs lcm)
LCM_DUMP      := $(BUILD)/wire/lcm_dump

.PHONY: lcmgen lcm-dump can-vectors test-wire

lcmgen: $(LCMGEN_STAMP)

# lcm-gen -c fails with a vague error if its output folder does not exist (PLATFORM.md).
$(LCMGEN_STAMP): $(LCM_DEFS) | $(SETUP_STAMP)
	@mkdir -p $(LCMGEN_C_DIR) $(LCMGEN_PY_DIR)
	$(LCMGEN) -c --c-cpath $(LCMGEN_C_DIR) --c-hpath $(LCMGEN_C_DIR) $(LCM_DEFS)
	$(LCMGEN) -p --ppath $(LCMGEN_PY_DIR) $(LCM_DEFS)
	@touch $@

$(LCMGEN_C_SRCS): $(LCMGEN_STAMP) ;

# Host tool of the LCM fingerprint/bytes test (tests/py/test_wire.py).
lcm-dump: $(LCM_DUMP)
$(LCM_DUMP): tests/lcm/lcm_dump.c $(LCMGEN_STAMP)
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) -O1 -I$(LCMGEN_C_DIR) $< $(LCMGEN_C_SRCS) -o $@ $(LCM_LIBS)

# Regenerate the committed CAN vectors after a change to can/tpm.dbc or the generator.
can-vectors: setup
	$(PY) tools/gen_can_vectors.py

test-wire: setup $(LCM_DUMP)
	$(PY) -m pytest -q tests/py/test_wire.py

TEST_TARGETS += test-wire
