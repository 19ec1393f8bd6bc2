# MuJoCo side of the bench: the C 2.2.2 reference stepper and the Python model/plant tests.
# Debian's libmujoco-dev (MuJoCo 2.2.2) has no pkg-config file: plain -lmujoco.

MJ_CFLAGS := -std=c99 -Wall -Wextra -Werror -Wdouble-promotion -Wshadow -O2 -ffp-contract=off

$(BUILD)/mj222/step_tpm: tests/mj222/step_tpm.c | setup
	@mkdir -p $(dir $@)
	$(CC) $(MJ_CFLAGS) $< -o $@ -lmujoco -lm

.PHONY: mj222 test-mujoco
mj222: $(BUILD)/mj222/step_tpm

test-mujoco: setup $(BUILD)/mj222/step_tpm
	STEP_TPM=$(BUILD)/mj222/step_tpm $(PY) -m pytest -q tests/py/test_model_mj.py \
	  tests/py/test_scenario.py tests/py/test_plant.py

TEST_TARGETS += test-mujoco
