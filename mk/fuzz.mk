# libFuzzer over the controller tick (tests/fuzz/fuzz_step.c), both precisions, under
# ASan + UBSan (clang 14, libclang-rt-14-dev / libfuzzer-14-dev from tools/setup.sh).
#
#   make fuzz        build build/fuzz/{float,double}/fuzz_step
#   make test-fuzz   run each for FUZZ_TIME seconds; any crash, sanitizer report or
#                    failed output check stops the run non-zero (crash-* files are left
#                    in build/fuzz/<prec>/). The corpus grows in build/fuzz/<prec>/corpus.

FUZZ_CC    ?= clang
FUZZ_TIME  ?= 30
FUZZ_DIR   := $(BUILD)/fuzz
FUZZ_FLAGS := -std=c99 -g -O1 -fsanitize=fuzzer,address,undefined \
  -fno-sanitize-recover=all -fno-omit-frame-pointer -Wall -Wextra -Werror -Wdouble-promotion
FUZZ_RUN   := -max_len=4096 -timeout=20 -rss_limit_mb=2048 -print_final_stats=1

.PHONY: fuzz test-fuzz

fuzz: $(FUZZ_DIR)/float/fuzz_step $(FUZZ_DIR)/double/fuzz_step

$(FUZZ_DIR)/%/fuzz_step: tests/fuzz/fuzz_step.c $(CORE_SRCS) $(CORE_HDRS) | $(SETUP_STAMP)
	@mkdir -p $(dir $@)
	$(FUZZ_CC) $(FUZZ_FLAGS) $(PREC_$*) $(BC_DEFS) $(CORE_INC) \
	  tests/fuzz/fuzz_step.c $(wildcard $(CORE_DIR)/*.c) -o $@ -lm

test-fuzz: setup fuzz
	@fail=""; for p in double float; do \
	  mkdir -p $(FUZZ_DIR)/$$p/corpus; \
	  echo "fuzz ($$p): $(FUZZ_TIME) s"; \
	  if UBSAN_OPTIONS=halt_on_error=1:print_stacktrace=1 \
	     $(FUZZ_DIR)/$$p/fuzz_step $(FUZZ_RUN) -max_total_time=$(FUZZ_TIME) \
	       -artifact_prefix=$(FUZZ_DIR)/$$p/ $(FUZZ_DIR)/$$p/corpus tests/fuzz/seeds \
	       > $(FUZZ_DIR)/$$p/log.txt 2>&1; then \
	    grep -E "DONE" $(FUZZ_DIR)/$$p/log.txt | tail -n 1; \
	  else \
	    grep -E "runtime error|ERROR|SUMMARY|Base64|Test unit written" $(FUZZ_DIR)/$$p/log.txt \
	      | head -n 12; \
	    fail="$$fail $$p"; \
	  fi; \
	done; \
	if [ -n "$$fail" ]; then echo "test-fuzz: FAILED:$$fail (logs in $(FUZZ_DIR)/<prec>/log.txt)" >&2; \
	  exit 1; fi
	@echo "test-fuzz: no crash in either precision"

TEST_TARGETS += test-fuzz
