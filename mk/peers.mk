# Embedded peers side by side (issue 14; docs/bench.md "Embedded peers"): TinyMPC and
# OSQP code generation on the QP form of our MPC, DAQP and OSQP on the ID-QPs, against
# our solvers, in C on the host and on the emulated Cortex-M4F (QEMU + insn plugin).
#
#   make bench-peers        full run; build/bench/peers.{json,md} (also run by make bench)
#   make peers-bin          generated code, host binaries and M4F images only
#   make test-peers         quick pipeline (build/peers-quick) + tests/py/test_peers.py
#
# Generated and fetched code lives under build/peers/ only: gen/ (OSQP and TinyMPC code
# generators, tools/peers/gen_peers.py), dl/ (DAQP's source distribution, by pip).

PEERS        := $(BUILD)/peers
PEERS_GEN    := $(PEERS)/gen
PEERS_HOST   := $(PEERS)/host
PEERS_M4F    := $(PEERS)/m4f
DAQP_VERSION := 0.11.0
DAQP_SRC     := $(PEERS)/dl/daqp-$(DAQP_VERSION)/csrc
# Rows of the firmware's ID-QP (bc_idqp.c: 6 torque, 5 foot, 6 joint-limit rows); the
# OSQP pattern is generated for it and its harness rejects a larger QP.
PEERS_IDQP_M := 17
PEERS_HORIZONS := 10 20
PEERS_SRC    := $(wildcard tools/peers/*.c tools/peers/*.cpp tools/peers/*.h)
PEERS_PY     := tools/peers/run_peers.py tools/peers/gen_peers.py tools/peers/mpc_qp.py

PEERS_CFLAGS := -std=c99 -O2 -Wall -Wextra -Werror -Wdouble-promotion -Itools/peers \
  -Itools/bench -I$(PEERS_GEN)
# Generated and third-party code: their own flags, our warnings off.
PEERS_GENCC  := -O2 -w
PEERS_WRAP   := -Wl,--wrap=malloc,--wrap=free,--wrap=calloc,--wrap=realloc
# TinyMPC: Eigen is header-only and shipped with the generated code.
peers_tiny_inc = -I$1 -I$1/include -I$1/include/Eigen -I$1/tinympc
peers_osqp_inc = -I$1 -I$1/inc/public -I$1/inc/private
PEERS_TINY_SRCS = src/tiny_data.cpp tinympc/admm.cpp tinympc/rho_benchmark.cpp

# M4F: the flags of mk/cross.mk; generated code at -Os without our warnings.
PEERS_M4F_CPU   := $(CROSS_CPU_m4f)
PEERS_M4F_OPT   := -Os -fno-math-errno -ffunction-sections -fdata-sections -fstack-usage
PEERS_M4F_CFLAGS := -std=c99 -Wall -Wextra -Werror -Wdouble-promotion $(PEERS_M4F_OPT) \
  -DPEER_FLOAT -Itools/peers -I$(PEERS_GEN)
# Heap-free TinyMPC: float, every Eigen matrix with fixed maximum storage (4 states x
# N = P + 1 knots; gen_peers.patch_tiny), no exceptions/RTTI, Eigen's asserts off
# (newlib's assert would bring stdio).
peers_tiny_m4f = -std=c++17 -w $(PEERS_M4F_OPT) -fno-exceptions -fno-rtti -DNDEBUG \
  -DPEER_FLOAT -DPEER_TINY_FLOAT -DPEER_TINY_MAXR=4 -DPEER_TINY_MAXC=$(shell echo $$(($1 + 1)))
PEERS_BOARD  := firmware/board/bc_startup.c firmware/board/bc_stack.c \
  firmware/hal/cortexm/bc_semihost.c
PEERS_M4F_LD := -nostartfiles --specs=nano.specs -T tools/peers/m4f.ld -Wl,--gc-sections \
  $(PEERS_WRAP)

.PHONY: bench-peers peers-bin peers-host peers-m4f test-peers

# ---- generated and fetched code ----
$(PEERS_GEN)/.done: tools/peers/gen_peers.py tools/peers/mpc_qp.py \
    sim_bridge/baselines/mpc_problem.py mk/peers.mk | setup
	$(PY) tools/peers/gen_peers.py --out $(PEERS_GEN) --idqp-m $(PEERS_IDQP_M)

$(DAQP_SRC)/.done: | setup
	@mkdir -p $(PEERS)/dl
	$(PY) -m pip download -q --no-deps --no-binary :all: daqp==$(DAQP_VERSION) -d $(PEERS)/dl
	tar xzf $(PEERS)/dl/daqp-$(DAQP_VERSION).tar.gz -C $(PEERS)/dl
	touch $@

# ---- host: one binary per (solver, problem); every one counts its heap use ----
CC_EACH := tools/peers/cc_each.sh

$(PEERS_HOST)/record: tools/peers/record.c $(CORE_C_ONLY) $(CORE_HDRS) tools/bench/bench_util.h
	@mkdir -p $(@D)
	$(CC) $(CSTD) -O2 -DBC_WCET_MARKS $(BC_DEFS) $(PREC_double) $(CORE_INC) -Itools/bench \
	  $< $(CORE_C_ONLY) -o $@ -lm

define PEERS_HOST_P
$(PEERS_HOST)/mpc_core_P$1: tools/peers/host_mpc.c tools/peers/mpc_core.c tools/peers/heap.c \
    $(PEERS_GEN)/.done $(CORE_C_ONLY) $(CORE_HDRS) $(PEERS_SRC)
	@mkdir -p $$(@D)
	$(CC) $(PEERS_CFLAGS) -DPEER_P=$1 $(BC_DEFS) $(PREC_double) $(CORE_INC) tools/peers/host_mpc.c \
	  tools/peers/mpc_core.c tools/peers/heap.c $(CORE_C_ONLY) -o $$@ -lm $(PEERS_WRAP)
$(PEERS_HOST)/mpc_tiny_P$1: tools/peers/host_mpc.c tools/peers/mpc_tiny.cpp tools/peers/heap.c \
    $(PEERS_GEN)/.done $(PEERS_SRC)
	@rm -rf $$@.o.d
	$(CC_EACH) $$@.o.d $(CXX) -std=c++17 $(PEERS_GENCC) -Itools/peers -I$(PEERS_GEN) \
	  $(call peers_tiny_inc,$(PEERS_GEN)/tiny_mpc$1) -DPEER_P=$1 -- tools/peers/mpc_tiny.cpp \
	  $(addprefix $(PEERS_GEN)/tiny_mpc$1/,$(PEERS_TINY_SRCS))
	$(CC_EACH) $$@.o.d $(CC) $(PEERS_CFLAGS) -DPEER_P=$1 -- tools/peers/host_mpc.c tools/peers/heap.c
	$(CXX) $$@.o.d/*.o -o $$@ -lm $(PEERS_WRAP)
endef
$(foreach P,$(PEERS_HORIZONS),$(eval $(call PEERS_HOST_P,$P)))

# OSQP: $1 generated folder, $2 prefix, $3 driver, $4 backend, $5 extra defines, $6 binary
define PEERS_HOST_OSQP
$(PEERS_HOST)/$6: tools/peers/$3 tools/peers/$4 tools/peers/heap.c $(PEERS_GEN)/.done $(PEERS_SRC)
	@rm -rf $$@.o.d
	$(CC_EACH) $$@.o.d $(CC) -std=c99 $(PEERS_GENCC) $(call peers_osqp_inc,$(PEERS_GEN)/$1) -- \
	  $(PEERS_GEN)/$1/src/*.c $(PEERS_GEN)/$1/$2workspace.c
	$(CC) $(PEERS_CFLAGS) $5 $(call peers_osqp_inc,$(PEERS_GEN)/$1) '-DPEER_OSQP_WS="$2workspace.h"' \
	  -DPEER_OSQP_SOLVER=$2solver tools/peers/$3 tools/peers/$4 tools/peers/heap.c $$@.o.d/*.o \
	  -o $$@ -lm $(PEERS_WRAP)
endef
peers_fdef = $(if $(filter f,$1),-DPEER_FLOAT)
# ($3 stripped: a call may break its line before it)
peers_host_osqp = $(eval $(call PEERS_HOST_OSQP,$1,$2,$(strip $3),$4,$5,$6))
$(foreach P,$(PEERS_HORIZONS),$(foreach r,f d,$(call peers_host_osqp,osqp_mpc$P_$r,mpc$P$r_,\
  host_mpc.c,mpc_osqp.c,-DPEER_P=$P $(call peers_fdef,$r),mpc_osqp_P$P_$r)))
$(foreach r,f d,$(call peers_host_osqp,osqp_idqp_$r,idqp$r_,host_idqp.c,idqp_osqp.c,\
  $(call peers_fdef,$r),idqp_osqp_$r))

$(PEERS_HOST)/idqp_core: tools/peers/host_idqp.c tools/peers/idqp_core.c tools/peers/heap.c \
    $(CORE_C_ONLY) $(CORE_HDRS) $(PEERS_SRC) $(PEERS_GEN)/.done
	@mkdir -p $(@D)
	$(CC) $(PEERS_CFLAGS) $(BC_DEFS) $(PREC_double) $(CORE_INC) tools/peers/host_idqp.c \
	  tools/peers/idqp_core.c tools/peers/heap.c $(CORE_C_ONLY) -o $@ -lm $(PEERS_WRAP)

$(PEERS_HOST)/idqp_daqp: tools/peers/host_idqp.c tools/peers/idqp_daqp.c tools/peers/heap.c \
    $(DAQP_SRC)/.done $(PEERS_SRC) $(PEERS_GEN)/.done
	@rm -rf $@.o.d
	$(CC_EACH) $@.o.d $(CC) -std=c99 $(PEERS_GENCC) -I$(DAQP_SRC)/include -- $(DAQP_SRC)/src/*.c
	$(CC) $(PEERS_CFLAGS) -I$(DAQP_SRC)/include tools/peers/host_idqp.c tools/peers/idqp_daqp.c \
	  tools/peers/heap.c $@.o.d/*.o -o $@ -lm $(PEERS_WRAP)

PEERS_HOST_BINS := $(PEERS_HOST)/record $(PEERS_HOST)/idqp_core $(PEERS_HOST)/idqp_daqp \
  $(PEERS_HOST)/idqp_osqp_f $(PEERS_HOST)/idqp_osqp_d \
  $(foreach P,$(PEERS_HORIZONS),$(PEERS_HOST)/mpc_core_P$P $(PEERS_HOST)/mpc_tiny_P$P \
    $(PEERS_HOST)/mpc_osqp_P$P_f $(PEERS_HOST)/mpc_osqp_P$P_d)
peers-host: $(PEERS_HOST_BINS)

# ---- M4F images: float32, one per (solver, problem), plus an empty-backend baseline ----
ARM_CXX ?= arm-none-eabi-g++
PEERS_M4F_CC = $(ARM_CC) $(PEERS_M4F_CPU)
# $1 data folder, $2 image, $3 link driver, $4 backend objects' commands (into $$@.o.d),
# $5 m4f_main.c defines
define PEERS_M4F_IMAGE
$(PEERS_M4F)/$1/$2.elf: tools/peers/m4f_main.c tools/peers/heap.c tools/peers/m4f.ld \
    $(PEERS_SRC) $(PEERS)/$1/.data $(PEERS_BOARD) $(PEERS_GEN)/.done $(DAQP_SRC)/.done \
    $(CORE_C_ONLY) $(CORE_HDRS) | cross-toolchain
	@rm -rf $$@.o.d
	$4
	$(CC_EACH) $$@.o.d $(PEERS_M4F_CC) $(PEERS_M4F_CFLAGS) $5 -I$(PEERS)/$1 -Ifirmware/board \
	  -Ifirmware/hal/cortexm -- tools/peers/m4f_main.c tools/peers/heap.c $(PEERS_BOARD)
	$3 $(PEERS_M4F_CPU) $(PEERS_M4F_LD) -Wl,-Map=$$@.map $$@.o.d/*.o -lm -o $$@
endef
peers_m4f_core = $(CC_EACH) $$@.o.d $(PEERS_M4F_CC) $(PEERS_M4F_CFLAGS) $(PREC_float) $(BC_DEFS) \
  $(CORE_INC) $2 -- $1 $(CORE_C_ONLY)
peers_m4f_osqp = $(CC_EACH) $$@.o.d $(PEERS_M4F_CC) -std=c99 -w $(PEERS_M4F_OPT) \
  $(call peers_osqp_inc,$(PEERS_GEN)/$1) -- $(PEERS_GEN)/$1/src/*.c $(PEERS_GEN)/$1/$2workspace.c; \
  $(CC_EACH) $$@.o.d $(PEERS_M4F_CC) $(PEERS_M4F_CFLAGS) $3 $(call peers_osqp_inc,$(PEERS_GEN)/$1) \
  '-DPEER_OSQP_WS="$2workspace.h"' -DPEER_OSQP_SOLVER=$2solver -- tools/peers/$4
peers_m4f_tiny = $(CC_EACH) $$@.o.d $(ARM_CXX) $(PEERS_M4F_CPU) $(call peers_tiny_m4f,$1) \
  -Itools/peers -I$(PEERS_GEN) $(call peers_tiny_inc,$(PEERS_GEN)/tiny_mpc$1) -DPEER_P=$1 -- \
  tools/peers/mpc_tiny.cpp $(addprefix $(PEERS_GEN)/tiny_mpc$1/,$(PEERS_TINY_SRCS))
peers_m4f_daqp = $(CC_EACH) $$@.o.d $(PEERS_M4F_CC) -std=c99 -w $(PEERS_M4F_OPT) \
  -DDAQP_SINGLE_PRECISION -I$(DAQP_SRC)/include -- $(DAQP_SRC)/src/*.c; \
  $(CC_EACH) $$@.o.d $(PEERS_M4F_CC) $(PEERS_M4F_CFLAGS) -DDAQP_SINGLE_PRECISION \
  -I$(DAQP_SRC)/include -- tools/peers/idqp_daqp.c
peers_m4f_null = $(CC_EACH) $$@.o.d $(PEERS_M4F_CC) $(PEERS_M4F_CFLAGS) $1 -- tools/peers/mpc_null.c

# $1: data folder name under build/peers (data, data-quick); the image name is stripped,
# so that calls may break lines
peers_img = $(eval $(call PEERS_M4F_IMAGE,$1,$(strip $2),$3,$4,$5))
define PEERS_M4F_SET
$(foreach P,$(PEERS_HORIZONS),\
$(call peers_img,$1,mpc_core_P$P,$(ARM_CC),\
  $(call peers_m4f_core,tools/peers/mpc_core.c,-DPEER_P=$P),-DPEER_P=$P)\
$(call peers_img,$1,mpc_osqp_P$P,$(ARM_CC),\
  $(call peers_m4f_osqp,osqp_mpc$P_f,mpc$Pf_,-DPEER_P=$P,mpc_osqp.c),-DPEER_P=$P)\
$(call peers_img,$1,mpc_tiny_P$P,$(ARM_CXX),$(call peers_m4f_tiny,$P),-DPEER_P=$P)\
$(call peers_img,$1,mpc_null_P$P,$(ARM_CC),$(call peers_m4f_null,-DPEER_P=$P),-DPEER_P=$P))\
$(call peers_img,$1,idqp_core,$(ARM_CC),$(call peers_m4f_core,tools/peers/idqp_core.c,),)\
$(call peers_img,$1,idqp_osqp,$(ARM_CC),$(call peers_m4f_osqp,osqp_idqp_f,idqpf_,,idqp_osqp.c),)\
$(call peers_img,$1,idqp_daqp,$(ARM_CC),$(peers_m4f_daqp),)\
$(call peers_img,$1,idqp_null,$(ARM_CC),$(call peers_m4f_null,),)
endef
peers_m4f_elfs = $(addprefix $(PEERS_M4F)/$1/,$(addsuffix .elf,idqp_core idqp_osqp idqp_daqp \
  idqp_null $(foreach P,$(PEERS_HORIZONS),mpc_core_P$P mpc_osqp_P$P mpc_tiny_P$P mpc_null_P$P)))

# ---- recorded problems and the run ----
# $1 folder name (peers, peers-quick), $2 run_peers.py options
define PEERS_RUN
$(PEERS)/$1/.data: $(PEERS_HOST)/record $(PEERS_PY) tools/bench/run_bench.py | setup core
	$(PY) tools/peers/run_peers.py record --data $(PEERS)/$1 --bin $(PEERS_HOST) $2
$(PEERS)/$1/peers.json: $(PEERS)/$1/.data $(PEERS_HOST_BINS) $(call peers_m4f_elfs,$1) \
    $(QEMU_PLUGIN) $(PEERS_PY)
	$(PY) tools/peers/run_peers.py run --data $(PEERS)/$1 --bin $(PEERS_HOST) \
	  --m4f $(PEERS_M4F)/$1 --plugin $(QEMU_PLUGIN) $2
endef
$(eval $(call PEERS_M4F_SET,data))
$(eval $(call PEERS_M4F_SET,data-quick))
$(eval $(call PEERS_RUN,data,))
$(eval $(call PEERS_RUN,data-quick,--quick))

peers-m4f: $(call peers_m4f_elfs,data)
peers-bin: peers-host peers-m4f

# The full run always runs again (timing), and publishes into build/bench/.
bench-peers: $(PEERS_HOST_BINS) $(call peers_m4f_elfs,data) $(PEERS)/data/.data \
    $(QEMU_PLUGIN) | setup
	$(PY) tools/peers/run_peers.py run --data $(PEERS)/data --bin $(PEERS_HOST) \
	  --m4f $(PEERS_M4F)/data --plugin $(QEMU_PLUGIN) --publish $(BUILD)/bench

test-peers: $(PEERS)/data-quick/peers.json | setup
	PEERS_QUICK=$(PEERS)/data-quick $(PY) -m pytest -q tests/py/test_peers.py

TEST_TARGETS += test-peers
