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


# ---------------------------------------------------------------- cycle model
KERNELS = ROOT / "build" / "cross" / "m4f-f32" / "cycle_kernels.elf"


def kernel_cycles(p: int, w: int) -> dict[str, int]:
    """Cycles of each kernel of tools/qemu_plugin/cycle_kernels.c, summed by hand from the
    Cortex-M4 TRM's table as m4_cycles.h states it: P = taken-branch refill, W = flash wait
    states (on each taken branch and each literal load)."""
    br = 1 + p + w                      # a taken branch (B, BL, BX, BNE taken)
    return {
        "empty": 2 * br,                # the frame: begin marker's bx lr + bl to the end
        "alu": 64,                      # 64 x ADDS
        "ldr": 2 + 31,                  # 32 neighbouring LDRs pipeline: N + 1
        "ldr_alu": 32 * (2 + 1),        # an ADDS between: each LDR 2
        "ldm": 4 * (2 * (1 + 8)),       # PUSH.W / POP.W of 8 registers: 1 + N
        "loop": 1 + 16 + 15 * br + 1,   # MOVS; 16 SUBS; BNE taken 15 times, then not
        "call": 4 * 2 * br,             # BL + BX LR
        "mul": 8 * (1 + 1),             # MULS + MLA
        "div": 4 * 12,                  # SDIV at its bound
        "vadd": 16 * 1, "vmla": 16 * 3, "vfma": 8 * 3, "vdiv": 8 * 14, "vsqrt": 8 * 14,
        "vldr": 8 * 2,
        "vpush": 2 * 2 * (1 + 8),       # VPUSH / VPOP of 8 words
        "literal": (2 + 7) + 8 * w,     # 8 pipelined literal loads, each from flash
        "hold": 64,                     # 64 x ADDS in a hold region, inside "outer":
        "outer": 32 + 2 * br,           # 2 x 16 ADDS, the hold's call and return; not its 64
    }


@pytest.mark.parametrize("p,w", [(3, 0), (1, 0), (2, 5)])
def test_cycle_model_on_kernels(built: None, p: int, w: int) -> None:
    """Every kernel's region cycles, less the empty frame, equal the hand sum, both runs
    (fresh translation and cached blocks); instructions are still counted exactly."""
    res = qemu_insn.run_plugin(KERNELS, MACHINE, PLUGIN, timeout=60,
                               plugin_args=f",refill={p},ws={w}")
    assert res.exit_code == 0, res.stderr
    want = kernel_cycles(p, w)
    got: dict[str, list[int]] = {}
    for r in res.records:
        got.setdefault(r.region, []).append(r.cycles)
    assert sorted(got) == sorted(want) and all(len(v) == 2 for v in got.values()), got
    frame = got["empty"][0]
    assert got["empty"] == [want["empty"]] * 2
    for k, n in want.items():
        if k != "empty":
            assert [c - frame for c in got[k]] == [n, n], (k, got[k], n)
    by = {(r.region, r.seq): r.insns for r in res.records}
    assert by[("alu", 0)] - by[("empty", 0)] == 64 and by[("ldr", 1)] - by[("empty", 1)] == 32
    taken = {r.region: r.taken for r in res.records if r.seq == 0}
    assert taken["empty"] == 2 and taken["loop"] - 2 == 15 and taken["call"] - 2 == 8, taken
    assert taken["alu"] == taken["vdiv"] == 2, taken
