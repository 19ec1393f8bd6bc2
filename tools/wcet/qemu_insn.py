"""Instruction counts of marker regions of a Cortex-M image under QEMU.

Two independent ways to count, so that each checks the other:

* ``run_plugin``: the TCG plugin tools/qemu_plugin/insn_count.c (fast, exact, used for WCET);
* ``run_singlestep``: no plugin; ``-singlestep -d exec,nochain`` logs one line per executed
  instruction, and the lines between marker entries are counted.

Both count region r from the first instruction of ``bc_mark_<r>_begin`` (included) to the
first instruction of ``bc_mark_<r>_end`` (excluded).

CLI: ``python tools/wcet/qemu_insn.py --machine mps2-an386 --plugin LIB.so PROG.elf``
prints the records (region, instructions, sequence index).
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

QEMU = "qemu-system-arm"
NM = "arm-none-eabi-nm"
QEMU_ARGS = ["-nographic", "-monitor", "none", "-serial", "none",
             "-semihosting-config", "enable=on,target=native"]
_MARK_RE = re.compile(r"^bc_mark_(\w+)_(begin|end)$")
# QEMU 7.2 exec log: "Trace 0: 0x7f.. [cs_base/pc/flags/cflags] symbol"
_TRACE_RE = re.compile(r"^Trace \d+: 0x[0-9a-f]+ \[[0-9a-f]+/([0-9a-f]+)/")


@dataclass(frozen=True)
class RegionRecord:
    """One executed instance of a marker region."""
    region: str
    insns: int
    seq: int   # instance index of this region, from 0
    cycles: int | None = None   # Cortex-M4 cycle model (plugin only; m4_cycles.h)
    taken: int | None = None    # taken branches: cycles at refill P' = cycles + (P' - P) taken


@dataclass(frozen=True)
class RunResult:
    records: list[RegionRecord]
    exit_code: int
    stdout: str
    stderr: str


def tools_available() -> bool:
    """True when QEMU and the cross binutils are on PATH."""
    return shutil.which(QEMU) is not None and shutil.which(NM) is not None


def marker_addresses(elf: Path) -> dict[str, tuple[int, int]]:
    """{region: (begin address, end address)} from the ELF symbols, Thumb bit cleared."""
    out = subprocess.run([NM, str(elf)], check=True, capture_output=True, text=True).stdout
    found: dict[str, dict[str, int]] = {}
    for line in out.splitlines():
        parts = line.split()
        if len(parts) != 3 or parts[1] not in "Tt":
            continue
        m = _MARK_RE.match(parts[2])
        if m:
            found.setdefault(m.group(1), {})[m.group(2)] = int(parts[0], 16) & ~1
    return {r: (a["begin"], a["end"]) for r, a in found.items() if len(a) == 2}


def parse_records(text: str) -> list[RegionRecord]:
    """Parses the plugin's output file: lines "<region> <insns> <seq> <cycles> <taken>"
    (the last two absent from older plugin builds)."""
    recs = []
    for line in text.splitlines():
        parts = line.split()
        if 3 <= len(parts) <= 5 and not line.startswith("#"):
            nums = [int(x) for x in parts[1:]] + [None] * (5 - len(parts))
            recs.append(RegionRecord(parts[0], *nums))
    return recs


def _qemu(machine: str, elf: Path, extra: list[str], timeout: float) -> subprocess.CompletedProcess:
    cmd = [QEMU, "-M", machine, *QEMU_ARGS, "-kernel", str(elf), *extra]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout)


def run_plugin(elf: Path, machine: str, plugin: Path, timeout: float = 600.0,
               plugin_args: str = "", extra: list[str] | None = None) -> RunResult:
    """Runs the image with the instruction-count plugin and returns its region records.
    plugin_args: more plugin options (",refill=2,ws=5"); extra: more QEMU arguments."""
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "regions.txt"
        p = _qemu(machine, elf, ["-plugin", f"{plugin},elf={elf},out={out}{plugin_args}",
                                 *(extra or [])], timeout)
        text = out.read_text() if out.exists() else ""
    return RunResult(parse_records(text), p.returncode, p.stdout, p.stderr)


def run_singlestep(elf: Path, machine: str, timeout: float = 600.0) -> RunResult:
    """Plugin-free count: one exec-log line per instruction with -singlestep and nochain."""
    marks = marker_addresses(elf)
    begin_of = {b: r for r, (b, _) in marks.items()}
    end_of = {e: r for r, (_, e) in marks.items()}
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / "exec.log"
        p = _qemu(machine, elf, ["-singlestep", "-d", "exec,nochain", "-D", str(log)], timeout)
        start: dict[str, int] = {}
        seq: dict[str, int] = {}
        recs: list[RegionRecord] = []
        index = 0
        with open(log) as f:
            for line in f:
                m = _TRACE_RE.match(line)
                if not m:
                    continue
                pc = int(m.group(1), 16)
                if pc in begin_of:
                    start[begin_of[pc]] = index
                elif pc in end_of and end_of[pc] in start:
                    r = end_of[pc]
                    n = seq.get(r, 0)
                    recs.append(RegionRecord(r, index - start.pop(r), n))
                    seq[r] = n + 1
                index += 1
    return RunResult(recs, p.returncode, p.stdout, p.stderr)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("elf", type=Path)
    ap.add_argument("--machine", default="mps2-an386")
    ap.add_argument("--plugin", type=Path, help="libinsn_count.so (default: -singlestep count)")
    args = ap.parse_args(argv)
    res = (run_plugin(args.elf, args.machine, args.plugin) if args.plugin
           else run_singlestep(args.elf, args.machine))
    for r in res.records:
        print(f"{r.region} {r.insns} {r.seq}")
    sys.stderr.write(res.stderr)
    return res.exit_code


if __name__ == "__main__":
    sys.exit(main())
