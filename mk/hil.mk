# HIL bench (SPEC 8): the firmware host executable and the lock-step HIL runs.
#
#   build/host/bc_fw           firmware host build, double (a copy of build/host/double/bc_fw)
#   build/host/float/bc_fw     the same in float32
#   make hil-lcm               HVT in lock-step over LCM, inside tools/netns_run.sh; prints
#                              the run JSON (HIL_DURATION s, default the scenario's 30 s)
#   make hil-can               HVT in lock-step over SocketCAN vcan0, inside tools/vm/vm_run.sh
#                              (a QEMU VM on machines without CAN); prints the run JSON
#   make hil-rt                RIST (run 0, 5 s) in real time over LCM with 5 % drops and
#                              2 ms delay, SCHED_FIFO when permitted, logged
#                              (sim_bridge.hil.lcm_logger)
#                              to build/hil/rt/run.lcmlog and replayed (build/hil/rt/replay)
#   make test-hil              tests/py/test_hil.py and test_hil_logs.py (start the runners)
#
# See docs/hil.md (logs, replay, CAN bus load, the real-time premise).
#
# The core is compiled with the strict flags and no feature macros (it includes no OS
# header); the app, the Linux HAL and the lcm-gen C code get POSIX/Linux interfaces.

# mk/*.mk are read in name order, so wire.mk's LCMGEN_* are not defined yet when the rules
# below are expanded: the same paths, spelled here (wire.mk owns the generation rule).
FW_LCMGEN_DIR   := $(BUILD)/lcmgen/c
FW_LCMGEN_STAMP := $(BUILD)/lcmgen/.stamp
FW_LCMGEN_SRCS  := $(patsubst lcm/tpm/%.lcm,$(FW_LCMGEN_DIR)/tpm_%.c,$(sort $(wildcard lcm/tpm/*.lcm)))
FW_APP_SRCS := $(wildcard firmware/app/*.c) $(wildcard firmware/hal/linux/*.c)
FW_APP_HDRS := $(wildcard firmware/app/*.h) $(wildcard firmware/hal/linux/*.h)
FW_APP_DEFS := -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE
FW_APP_INC   = $(CORE_INC) -Ifirmware/app -Ifirmware/hal/linux -I$(FW_LCMGEN_DIR)
FW_LCMGEN_CFLAGS := -std=c99 -O2 -Wall -Werror
FW_OBJ      := $(BUILD)/fw

define FW_PREC_RULES
$(FW_OBJ)/$1/core/%.o: firmware/core/%.c $(CORE_HDRS)
	@mkdir -p $$(@D)
	$$(CC) $$(CSTD) $$(OPT) -c $$(PREC_$1) $$(BC_DEFS) $$(CORE_INC) $$< -o $$@
$(FW_OBJ)/$1/msg/%.o: firmware/msg/%.c $(CORE_HDRS)
	@mkdir -p $$(@D)
	$$(CC) $$(CSTD) $$(OPT) -c $$(PREC_$1) $$(BC_DEFS) $$(CORE_INC) $$< -o $$@
$(FW_OBJ)/$1/app/%.o: firmware/app/%.c $(CORE_HDRS) $(FW_APP_HDRS) $(FW_LCMGEN_STAMP)
	@mkdir -p $$(@D)
	$$(CC) $$(CSTD) $$(OPT) $$(FW_APP_DEFS) -c $$(PREC_$1) $$(BC_DEFS) $$(FW_APP_INC) $$< -o $$@
$(FW_OBJ)/$1/hal/%.o: firmware/hal/linux/%.c $(CORE_HDRS) $(FW_APP_HDRS)
	@mkdir -p $$(@D)
	$$(CC) $$(CSTD) $$(OPT) $$(FW_APP_DEFS) -c $$(PREC_$1) $$(BC_DEFS) $$(FW_APP_INC) $$< -o $$@
$(FW_OBJ)/$1/lcmgen/%.o: $(FW_LCMGEN_DIR)/%.c $(FW_LCMGEN_STAMP)
	@mkdir -p $$(@D)
	$$(CC) $$(FW_LCMGEN_CFLAGS) $$(FW_APP_DEFS) -I$(FW_LCMGEN_DIR) -c $$< -o $$@
FW_OBJS_$1 := $$(patsubst firmware/core/%.c,$(FW_OBJ)/$1/core/%.o,$$(filter firmware/core/%,$(CORE_SRCS))) \
  $$(patsubst firmware/msg/%.c,$(FW_OBJ)/$1/msg/%.o,$$(filter firmware/msg/%,$(CORE_SRCS))) \
  $$(patsubst firmware/app/%.c,$(FW_OBJ)/$1/app/%.o,$$(filter firmware/app/%,$(FW_APP_SRCS))) \
  $$(patsubst firmware/hal/linux/%.c,$(FW_OBJ)/$1/hal/%.o,$$(filter firmware/hal/linux/%,$(FW_APP_SRCS))) \
  $$(patsubst $(FW_LCMGEN_DIR)/%.c,$(FW_OBJ)/$1/lcmgen/%.o,$(FW_LCMGEN_SRCS))
$(BUILD)/host/$1/bc_fw: $$(FW_OBJS_$1) | $(SETUP_STAMP)
	@mkdir -p $$(@D)
	$$(CC) $$(FW_OBJS_$1) -o $$@ $$(LCM_LIBS) -lm
endef
$(foreach p,double float,$(eval $(call FW_PREC_RULES,$p)))

# Through a rename: a running bc_fw (Text file busy) must not fail the build.
$(BUILD)/host/bc_fw: $(BUILD)/host/double/bc_fw
	cp $< $@.tmp && mv -f $@.tmp $@

.PHONY: bc_fw hil-lcm hil-can test-hil
bc_fw: $(BUILD)/host/bc_fw $(BUILD)/host/float/bc_fw

# make hil-lcm / hil-can: the full 30 s HVT by default (HIL_DURATION overrides it; HVT
# steps at 5 and 20 s, so it must stay above 20). Measured here: hil-lcm about 30 s;
# hil-can about 10-15 min, since the VM runs under QEMU TCG at about 1/20 of real time.
#
# make test runs them shortened (test-hil-lcm, test-hil-can): HVT with its height steps
# compressed to 0.5 s and 1.0 s, 1.5 s in all (build/hil/hvt_short.toml, written below),
# and checks that every lock-step tick was answered; plus tests/py/test_hil.py (test-hil).
HIL_SCENARIO ?= tests/scenarios/hvt.toml
HIL_DURATION ?=
HIL_OUT      ?= $(BUILD)/hil
hil_dur = $(if $(HIL_DURATION),--duration $(HIL_DURATION))
HIL_SHORT    := $(BUILD)/hil/hvt_short.toml
# Last stdout line = run JSON: fail unless every tick got its command.
hil_check = $(PY) -c 'import json, sys; d = json.loads(sys.stdin.read().splitlines()[-1]); \
  h = d["hil"]; print("hil-$1: ticks", d["ticks"], "timeouts", h["lockstep_timeouts"], \
  "firmware steps", h["firmware"]["steps"], "wall_s", d["wall_s"]); \
  sys.exit(h["lockstep_timeouts"] != 0 or h["firmware"]["steps"] != d["ticks"])'

hil-lcm: setup bc_fw core
	@mkdir -p $(HIL_OUT)
	set -o pipefail; tools/netns_run.sh $(PY) -m sim_bridge hil $(HIL_SCENARIO) \
	  --transport lcm --mode lockstep $(hil_dur) --out $(HIL_OUT)/lcm | tee $(HIL_OUT)/lcm.log

hil-can: setup bc_fw core
	@mkdir -p $(HIL_OUT)
	set -o pipefail; tools/vm/vm_run.sh --timeout 3600 $(PY) -m sim_bridge hil \
	  $(HIL_SCENARIO) --transport can --mode lockstep $(hil_dur) --out $(HIL_OUT)/can \
	  | tee $(HIL_OUT)/can.log

$(HIL_SHORT): mk/hil.mk
	@mkdir -p $(@D)
	printf '%s\n' 'kind = "hvt"' 'name = "hvt_short"' 'duration_s = 1.5' 'seed = 3' \
	  '[perturbation]' 'q_rad = 0.1' 'qd_rad_s = 0.1' '[reference]' \
	  'height = [[0.0, 0.9], [0.5, 0.8], [1.0, 1.0]]' >$@

.PHONY: test-hil-lcm test-hil-can
test-hil-lcm: $(HIL_SHORT)
	$(MAKE) --no-print-directory hil-lcm HIL_SCENARIO=$(HIL_SHORT) HIL_DURATION= \
	  HIL_OUT=$(BUILD)/hil/short
	tail -n 1 $(BUILD)/hil/short/lcm.log | $(call hil_check,lcm)

test-hil-can: $(HIL_SHORT)
	$(MAKE) --no-print-directory hil-can HIL_SCENARIO=$(HIL_SHORT) HIL_DURATION= \
	  HIL_OUT=$(BUILD)/hil/short
	tail -n 1 $(BUILD)/hil/short/can.log | $(call hil_check,can)

.PHONY: hil-rt
hil-rt: setup bc_fw core
	@mkdir -p $(HIL_OUT)/rt
	set -o pipefail; tools/netns_run.sh $(PY) -m sim_bridge hil tests/scenarios/rist.toml \
	  --transport lcm --mode realtime --duration 5 --run-index 0 --drop 0.05 --delay-ms 2 \
	  --rt-priority 20 --out $(HIL_OUT)/rt --lcm-log $(HIL_OUT)/rt/run.lcmlog \
	  | tee $(HIL_OUT)/rt.log
	$(PY) -m sim_bridge hil replay $(HIL_OUT)/rt/run.lcmlog --scenario tests/scenarios/rist.toml \
	  --out $(HIL_OUT)/rt/replay | tail -n 1 >$(HIL_OUT)/rt/replay.json

# tests/py/test_hil.py: about 3 min here (one VM boot for the CAN checks, about 2.5 min of
# it: a 5.5 s compressed HVT in lock-step under TCG); test_hil_logs.py: about 5 s.
test-hil: setup bc_fw core
	$(PY) -m pytest -q tests/py/test_hil.py tests/py/test_hil_logs.py

TEST_TARGETS += test-hil-lcm test-hil-can test-hil
