"""Cross-check of the QEMU instruction-count plugin (tools/qemu_plugin/insn_count.c).

The plugin's per-region counts on a small marker program must match a plugin-free count
(-singlestep -d exec,nochain: one log line per instruction) within 5 instructions, be
repeatable run to run, and show the work the program does in each region.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "wcet"))
import qemu_insn  # noqa: E402

ELF = ROOT / "build" / "cross" / "m4f-f32" / "plugin_selftest.elf"
PLUGIN = ROOT / "build" / "cross" / "tools" / "libinsn_count.so"
MACHINE = "mps2-an386"
EDGE_TOL = 5  # instructions of allowed disagreement at region edges
REPS = 4      # SELFTEST_REPS in tools/qemu_plugin/selftest.c

pytestmark = pytest.mark.skipif(not qemu_insn.tools_available(),
                                reason="qemu-system-arm / arm-none-eabi binutils missing")


@pytest.fixture(scope="module")
def built() -> None:
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    subprocess.run(["make", "-s", "plugin-selftest"], cwd=ROOT, env=env, check=True,
                   stdout=subprocess.DEVNULL)


def test_plugin_matches_singlestep(built: None) -> None:
    plug = qemu_insn.run_plugin(ELF, MACHINE, PLUGIN, timeout=120)
    step = qemu_insn.run_singlestep(ELF, MACHINE, timeout=120)
    assert plug.exit_code == 0, plug.stderr
    assert step.exit_code == 0, step.stderr
    assert len(plug.records) == 4 * REPS
    assert [(r.region, r.seq) for r in plug.records] == [(r.region, r.seq) for r in step.records]
    for p, s in zip(plug.records, step.records):
        assert abs(p.insns - s.insns) <= EDGE_TOL, (p, s)


def test_plugin_repeatable_and_sensible(built: None) -> None:
    a = qemu_insn.run_plugin(ELF, MACHINE, PLUGIN, timeout=120).records
    b = qemu_insn.run_plugin(ELF, MACHINE, PLUGIN, timeout=120).records
    assert a == b
    by = {(r.region, r.seq): r.insns for r in a}
    for k in range(REPS):
        # The tick contains the three other regions.
        inner = by[("est", k)] + by[("mpc", k)] + by[("idqp", k)]
        assert inner < by[("tick", k)] < inner + 40
    # est does work(5 + k): the same number of extra instructions per extra iteration.
    steps = {by[("est", k + 1)] - by[("est", k)] for k in range(REPS - 1)}
    assert len(steps) == 1 and 3 <= steps.pop() <= 12
