# Isolated runners (SPEC 8): tools/netns_run.sh runs a command in a private network
# namespace where LCM multicast works on lo; tools/vm/vm_run.sh runs a command where
# SocketCAN vcan0 exists, booting a QEMU TCG VM when the host kernel has no CAN.  The
# first VM run downloads the Debian kernel package once into build/vm/ (cached there).
.PHONY: test-runners
TEST_TARGETS += test-runners

test-runners: setup
	$(PY) -m pytest -q tests/py/test_runners.py
