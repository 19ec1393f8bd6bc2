# Host benchmarks (SPEC section 10; docs/bench.md).
#
#   make bench        full run: C harness (both precisions) + peers + section 5.1 Monte
#                     Carlo; writes build/bench/report.{json,md} and figures, prints the
#                     table with the budgets; then make bench-peers (mk/peers.mk: the
#                     embedded peers, appended to report.md). Not part of `make test`.
#   make bench-smoke  tiny sizes, checks the tools run and the solutions agree (in make test)
#   make bench-bin    just the two C tools, per precision, in build/bench/<prec>/
#
# The core is compiled into each tool (-O2, same flags as the host libraries) with its
# region markers (BC_WCET_MARKS) defined by bench_core.c as clock reads.

BENCH_DIR   := $(BUILD)/bench
BENCH_HDRS  := tools/bench/bench_util.h
BENCH_FLAGS := -O2 -DBC_WCET_MARKS $(BC_DEFS) $(CORE_INC)
CORE_C_ONLY := $(wildcard $(CORE_DIR)/*.c)

.PHONY: bench bench-smoke bench-bin
TEST_TARGETS += bench-smoke

$(BENCH_DIR)/%/bench_core: tools/bench/bench_core.c $(BENCH_HDRS) $(CORE_C_ONLY) $(CORE_HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) $(BENCH_FLAGS) $(PREC_$*) -Itools/bench tools/bench/bench_core.c \
	  $(CORE_C_ONLY) -o $@ -lm

$(BENCH_DIR)/%/montecarlo: tools/bench/montecarlo.c $(BENCH_HDRS) $(CORE_C_ONLY) $(CORE_HDRS)
	@mkdir -p $(dir $@)
	$(CC) $(CSTD) $(OPT) $(BC_DEFS) $(CORE_INC) $(PREC_$*) -Itools/bench \
	  tools/bench/montecarlo.c $(CORE_C_ONLY) -o $@ -lm

bench-bin: $(foreach p,float double,$(BENCH_DIR)/$p/bench_core $(BENCH_DIR)/$p/montecarlo)

bench: setup core bench-bin
	$(PY) tools/bench/run_bench.py --out $(BENCH_DIR)
	$(MAKE) --no-print-directory bench-peers

bench-smoke: setup core bench-bin
	$(PY) -m pytest -q tests/py/test_bench.py
