"""Worst-case tick report of the Cortex-M targets (`make wcet`, SPEC section 10).

For each target (replay image firmware/board/wcet_main.c, core built with -DBC_WCET_MARKS)
it runs QEMU with the instruction-count plugin over the corpus of record_corpus.py and
reports:

* per region (tick, est, mpc, idqp) of the real steps: max / mean / p99 instructions and
  the worst input (scenario, window, time);
* the static bound of the tick with the MPC re-solved every tick: cap x worst single
  Newton iteration + the worst rest of the tick. Method: the image steps a copy of the
  controller with the iteration cap k = 0 .. cap-1 before the real step (cap); on the
  same input, iteration k costs M_k - M_(k-1) instructions of the mpc region (it includes
  its line search and the convergence checks that follow it), and the rest of tick i is
  T_i - (M_cap,i - M_0,i): estimator, ID-QP, safety and the MPC work outside the Newton
  loop (problem rebuild, shift, cold-start rollout, first gradient, final cost, publish).
  A least-squares fit of the mpc count against the iterations taken is reported as a
  cross-check of the per-iteration cost;
* stack: the static worst-case depth of bc_ctrl_step from the call graph (.ci) and the
  frame sizes (.su) of the marked objects; callees without data (libc/libm) are listed,
  and the painted high-water mark measured in the image bounds them; stack_bytes is the
  larger of the two;
* RAM: .data + .bss of the production core objects (make cross) + sizeof(bc_ctrl_t) +
  sizeof(bc_ctrl_cfg_t) (the application's static instance; the configuration may live in
  flash, it is counted anyway); .text: the text of the production core objects
  (firmware/core; `size` text, i.e. code and read-only data), and separately the library
  functions they call;
* agreement: the image's torques against the host double torques of the corpus;
* cycles (the M4F target): the same region figures and static bound in the plugin's
  Cortex-M4 cycle model (tools/qemu_plugin/m4_cycles.h, TRM instruction classes, taken
  branches at the TRM's worst refill P = 3, no flash wait states), and the tick max at
  refill 1 beside it, the model's optimistic end. The M7 dual-issues: no model for it.

Budgets come from budgets/wcet_budgets.json ("<field>": limit, checked as value <= limit).
Writes report.json and prints a table; exits 1 when a budget is broken (unless --no-enforce).
--check re-reads a written report against the budgets; --check-pil checks `make pil`'s
run.json against the split form's budgets ("pil").
"""

from __future__ import annotations

import argparse
import json
import re
import struct
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
import qemu_insn  # noqa: E402

SIZE = "arm-none-eabi-size"
NM = "arm-none-eabi-nm"
REGIONS = ("tick", "est", "mpc", "idqp")
PLUGIN_REFILL = 3   # the plugin's default taken-branch refill P (cycles)
ENTRY = "bc_ctrl_step"
_SU_RE = re.compile(r"(\d+) bytes \(([a-z,]+)\)")


@dataclass
class Target:
    name: str
    machine: str
    elf: Path
    marked_obj: Path    # marked objects: .su / .ci
    prod_obj: Path      # production objects of make cross: sizes


@dataclass
class TickOut:
    probes: int
    mode: int
    mpc_solved: int
    iters: int
    code: int
    stack: int
    tau: list[float]
    calls: list[dict[str, int]] = field(default_factory=list)   # probes 0..cap-1, real
    cycles: list[dict[str, int]] = field(default_factory=list)  # the same, M4 cycle model
    cycles_p1: list[dict[str, int]] = field(default_factory=list)  # the same at refill 1


def parse_target(spec: str) -> Target:
    name, machine, elf, marked, prod = spec.split(":")
    return Target(name, machine, Path(elf), Path(marked), Path(prod))


def decode_real(h: str) -> float:
    if len(h) == 8:
        return struct.unpack(">f", bytes.fromhex(h))[0]
    return struct.unpack(">d", bytes.fromhex(h))[0]


def parse_stdout(text: str) -> tuple[list[TickOut], dict[str, int]]:
    ticks: list[TickOut] = []
    summary: dict[str, int] = {}
    for line in text.splitlines():
        p = line.split()
        if p and p[0] == "T" and len(p) == 10:
            ticks.append(TickOut(*map(int, p[1:7]), [decode_real(x) for x in p[7:10]]))
        elif p and p[0] == "S" and len(p) == 7:
            keys = ("stack_peak", "sizeof_ctrl", "sizeof_cfg", "cap", "real_bytes", "paint")
            summary = dict(zip(keys, map(int, p[1:])))
    return ticks, summary


def group_calls(records: list[qemu_insn.RegionRecord], ticks: list[TickOut]) -> None:
    """Splits the plugin records into bc_ctrl_step calls (each ends with its tick record)
    and hands them to the ticks: the probes first, then the real step."""
    calls: list[dict[str, int]] = []
    cycles: list[dict[str, int]] = []
    cycles_p1: list[dict[str, int]] = []
    cur: dict[str, int] = {}
    cyc: dict[str, int] = {}
    cyc1: dict[str, int] = {}
    for r in records:
        cur[r.region] = r.insns
        cyc[r.region] = r.cycles or 0
        cyc1[r.region] = (r.cycles or 0) - (PLUGIN_REFILL - 1) * (r.taken or 0)
        if r.region == "tick":
            calls.append(cur)
            cycles.append(cyc)
            cycles_p1.append(cyc1)
            cur, cyc, cyc1 = {}, {}, {}
    need = sum(t.probes + 1 for t in ticks)
    if len(calls) != need or cur:
        raise RuntimeError(f"{len(calls)} tick records for {need} bc_ctrl_step calls")
    i = 0
    for t in ticks:
        t.calls = calls[i:i + t.probes + 1]
        t.cycles = cycles[i:i + t.probes + 1]
        t.cycles_p1 = cycles_p1[i:i + t.probes + 1]
        i += t.probes + 1


def stats(values: np.ndarray, labels: list[dict], idx: np.ndarray) -> dict:
    if len(values) == 0:
        return dict(n=0)
    k = int(np.argmax(values))
    return dict(n=int(len(values)), max=int(values[k]), mean=round(float(values.mean()), 1),
                p99=int(np.percentile(values, 99, method="higher")),
                worst=labels[int(idx[k])] | dict(tick=int(idx[k])))


def _calls(t: TickOut, unit: str) -> list[dict[str, int]]:
    """A tick's per-call region counts in `unit`: "insns", "cycles" (M4 model, refill
    PLUGIN_REFILL) or "cycles_p1" (the same at refill 1)."""
    return {"insns": t.calls, "cycles": t.cycles, "cycles_p1": t.cycles_p1}[unit]


def region_report(ticks: list[TickOut], labels: list[dict], unit: str = "insns") -> dict:
    out = {}
    for r in REGIONS:
        idx = np.array([i for i, t in enumerate(ticks) if r in t.calls[-1]], dtype=int)
        vals = np.array([_calls(ticks[i], unit)[-1][r] for i in idx], dtype=float)
        out[r] = stats(vals, labels, idx)
    return out


def iteration_bound(ticks: list[TickOut], labels: list[dict], cap: int,
                    unit: str = "insns") -> dict:
    """Static bound from the probes (see the module docstring), in `unit`."""
    it_max, it_where, rest_max, rest_where = 0, None, 0, None
    it_costs = []
    for i, t in enumerate(ticks):
        calls = _calls(t, unit)
        real = calls[-1]
        if "mpc" not in real:
            continue
        rest = real["tick"] - real.get("mpc", 0)
        if t.probes == cap and all("mpc" in c for c in calls):
            m = [c["mpc"] for c in calls]            # M_0 .. M_cap
            rest = real["tick"] - (m[-1] - m[0])
            for k in range(1, cap + 1):
                d = m[k] - m[k - 1]
                it_costs.append(d)
                if d > it_max:
                    it_max, it_where = d, labels[i] | dict(tick=i, iteration=k)
        if rest > rest_max:
            rest_max, rest_where = rest, labels[i] | dict(tick=i)
    # Cross-check: mpc count against iterations taken, least squares.
    xs = np.array([t.iters for t in ticks if "mpc" in t.calls[-1]], dtype=float)
    ys = np.array([_calls(t, unit)[-1]["mpc"] for t in ticks if "mpc" in t.calls[-1]],
                  dtype=float)
    fit = None
    if len(xs) > 2 and np.ptp(xs) > 0:
        b, a = np.polyfit(xs, ys, 1)
        fit = {f"{unit}_per_iter": round(float(b), 1), "intercept": round(float(a), 1)}
    nz = [c for c in it_costs if c > 0]
    return {"cap": cap, f"iter_max_{unit}": int(it_max), "iter_max_at": it_where,
            f"iter_mean_{unit}": round(float(np.mean(nz)), 1) if nz else 0.0,
            f"rest_max_{unit}": int(rest_max), "rest_max_at": rest_where,
            f"static_bound_{unit}": int(rest_max + cap * it_max), "regression": fit}


def static_stack(obj_dir: Path, entry: str = ENTRY) -> dict:
    """Worst-case depth from entry over the call graph of every .ci under obj_dir."""
    frame: dict[str, int] = {}
    qual: dict[str, str] = {}
    edges: dict[str, set[str]] = {}
    for ci in sorted(obj_dir.rglob("*.ci")):
        for line in ci.read_text().splitlines():
            m = re.search(r'node: \{ title: "([^"]+)" label: "([^"]*)"', line)
            if m:
                su = _SU_RE.search(m.group(2))
                if su:
                    frame[m.group(1)] = int(su.group(1))
                    qual[m.group(1)] = su.group(2)
                continue
            m = re.search(r'edge: \{ sourcename: "([^"]+)" targetname: "([^"]+)"', line)
            if m:
                edges.setdefault(m.group(1), set()).add(m.group(2))
    unknown: set[str] = set()
    memo: dict[str, tuple[int, list[str]]] = {}

    def depth(f: str, stack: tuple[str, ...]) -> tuple[int, list[str]]:
        if f in stack:
            raise RuntimeError(f"recursion through {f}")
        if f in memo:
            return memo[f]
        if f not in frame:
            unknown.add(f)
            return 0, [f]
        best, path = 0, []
        for g in sorted(edges.get(f, ())):
            d, p = depth(g, stack + (f,))
            if d > best or not path:
                best, path = d, p
        memo[f] = (frame[f] + best, [f] + path)
        return memo[f]

    if entry not in frame:
        raise RuntimeError(f"{entry} not found in the .ci files under {obj_dir}")
    d, path = depth(entry, ())
    dynamic = sorted(f for f in memo if qual.get(f, "static") != "static")
    return dict(static_bytes=d, path=[p.split(":")[-1] for p in path],
                callees_without_su=sorted(unknown), non_static_frames=dynamic)


def sizes(prod_obj: Path, elf: Path) -> dict:
    objs = sorted((prod_obj / "firmware" / "core").glob("*.o"))
    if not objs:
        raise RuntimeError(f"no production core objects under {prod_obj} (make cross)")
    out = subprocess.run([SIZE, *map(str, objs)], check=True, capture_output=True,
                         text=True).stdout.splitlines()[1:]
    text = data = bss = 0
    for line in out:
        p = line.split()
        text, data, bss = text + int(p[0]), data + int(p[1]), bss + int(p[2])
    defined, undef = set(), set()
    for o in objs:
        for line in subprocess.run([NM, str(o)], check=True, capture_output=True,
                                   text=True).stdout.splitlines():
            p = line.split()
            if len(p) == 2 and p[0] == "U":
                undef.add(p[1])
            elif len(p) == 3:
                defined.add(p[2])
    lib = sorted(undef - defined - {n for n in undef if n.startswith("bc_mark_")})
    lib_sizes = {}
    for line in subprocess.run([NM, "-S", str(elf)], check=True, capture_output=True,
                               text=True).stdout.splitlines():
        p = line.split()
        if len(p) == 4 and p[3] in lib and p[2] in "Tt":
            lib_sizes[p[3]] = int(p[1], 16)
    return dict(text_bytes=text, data_bytes=data, bss_bytes=bss, lib_callees=lib,
                lib_text_bytes=sum(lib_sizes.values()), lib_sizes=lib_sizes)


def _diff(ticks: list[TickOut], ref: list, labels: list[dict]) -> dict:
    host = np.array(ref, dtype=float)
    dev = np.array([t.tau for t in ticks], dtype=float)
    if host.shape != dev.shape:
        raise RuntimeError(f"torques: {dev.shape} from the image, {host.shape} in the corpus")
    diff = np.abs(dev - host).max(axis=1)
    k = int(np.argmax(diff))
    per: dict[str, float] = {}
    for lab, d in zip(labels, diff):
        per[lab["scenario"]] = max(per.get(lab["scenario"], 0.0), float(d))
    return dict(max_nm=float(diff[k]), worst=labels[k] | dict(tick=k),
                ticks_over_0p1_nm=int((diff > 0.1).sum()),
                per_scenario={s: float(f"{v:.3g}") for s, v in per.items()})


ENV_TICKS = 5   # rounding envelope: +-5 ticks (5 ms)


def _excess(ticks: list[TickOut], same: list, env1: list | None, labels: list[dict]) -> dict:
    """Per tick, |tau - host same| beyond twice the host's float32 rounding envelope
    (record_corpus.replay_host: the torque change of host replicas whose joint angles are
    one ulp off; None: no envelope, double). Where the problem is ill-conditioned
    (recovery: the ankle weight of 1000, torques on their limits) one rounding moves a
    torque by ~0.1 N m on the host itself; there the target may differ as much.
    Elsewhere the envelope is ~1e-3 N m, so a target error stands out."""
    host = np.array(same, dtype=float)
    dev = np.array([t.tau for t in ticks], dtype=float)
    env = np.zeros_like(host)
    if env1 is not None:
        # The sensitivity flickers from tick to tick (measured: 0.14 -> 0.004 -> 0.13 N m
        # on the knee in push_+15 as the active set toggles), so the envelope of a tick is
        # the largest within +-ENV_TICKS ticks of the same window.
        e1 = np.array(env1, dtype=float)
        win = np.array([lab["window"] for lab in labels])
        for i in range(len(e1)):
            lo, hi = max(0, i - ENV_TICKS), min(len(e1), i + ENV_TICKS + 1)
            env[i] = 2.0 * e1[lo:hi][win[lo:hi] == win[i]].max(axis=0)
    exc = (np.abs(dev - host) - env).max(axis=1)
    k = int(np.argmax(exc))
    return dict(max_nm=float(exc[k]), worst=labels[k] | dict(tick=k),
                envelope_max_nm=float(np.max(env)))


def agreement(ticks: list[TickOut], corpus: dict, real_bytes: int) -> dict:
    """Against the host double torques (the asserted number) and against the host build
    of the same precision (separates target/libm effects from float32 effects), also as
    the excess over the host's rounding envelope."""
    f32 = real_bytes == 4
    same = corpus["host_tau_float"] if f32 else corpus["host_tau"]
    dbl = _diff(ticks, corpus["host_tau"], corpus["labels"])
    return dict(max_torque_diff_nm=dbl["max_nm"], worst=dbl["worst"], vs_host_double=dbl,
                vs_host_same_precision=_diff(ticks, same, corpus["labels"]),
                excess_same_precision=_excess(ticks, same,
                                              corpus["host_tau_float_env"] if f32 else None,
                                              corpus["labels"]))


def write_ticks_csv(path: Path, ticks: list[TickOut], corpus: dict, cap: int) -> None:
    """Per-tick table of a target, for digging into the worst cases."""
    host = corpus["host_tau"]
    cols = ["tick", "scenario", "window", "t_s", "mode", "mpc_iters", "mpc_code", "stack",
            *REGIONS, *[f"mpc_cap{k}" for k in range(cap + 1)], "tau_diff_nm",
            "tau0", "tau1", "tau2"]
    rows = [",".join(cols)]
    for i, (t, lab) in enumerate(zip(ticks, corpus["labels"])):
        real = t.calls[-1]
        caps = [str(c.get("mpc", "")) for c in t.calls] if t.probes == cap else [""] * (cap + 1)
        diff = max(abs(a - b) for a, b in zip(t.tau, host[i]))
        rows.append(",".join([str(i), lab["scenario"], str(lab["window"]), f"{lab['t_s']:.3f}",
                              str(t.mode), str(t.iters), str(t.code), str(t.stack),
                              *[str(real.get(r, "")) for r in REGIONS], *caps, f"{diff:.3g}",
                              *[f"{x:.6g}" for x in t.tau]]))
    path.write_text("\n".join(rows) + "\n")


def run_target(t: Target, plugin: Path, corpus: dict, timeout: float,
               csv: Path | None = None) -> dict:
    res = qemu_insn.run_plugin(t.elf, t.machine, plugin, timeout=timeout)
    if res.exit_code != 0:
        raise RuntimeError(f"{t.name}: QEMU exit status {res.exit_code}\n{res.stderr[-2000:]}")
    # Semihosting console output (SYS_WRITE0) arrives on QEMU's stderr in 7.2.
    ticks, summ = parse_stdout(res.stdout + "\n" + res.stderr)
    if len(ticks) != len(corpus["labels"]) or not summ:
        raise RuntimeError(f"{t.name}: {len(ticks)} tick lines for {len(corpus['labels'])} ticks")
    group_calls(res.records, ticks)
    if csv:
        write_ticks_csv(csv, ticks, corpus, summ["cap"])
    labels = corpus["labels"]
    reg = region_report(ticks, labels)
    bound = iteration_bound(ticks, labels, summ["cap"])
    st = static_stack(t.marked_obj)
    sz = sizes(t.prod_obj, t.elf)
    ag = agreement(ticks, corpus, summ["real_bytes"])
    balance = [x for x in ticks if x.mode == 2]
    measured = summ["stack_peak"]
    cyc = {}
    if t.name.startswith("m4f"):
        # The plugin's cycle model is the Cortex-M4's (m4_cycles.h): reported for the M4F
        # target only (the M7 dual-issues and has other FPU timings).
        reg_c = region_report(ticks, labels, "cycles")
        bound_c = iteration_bound(ticks, labels, summ["cap"], "cycles")
        cyc = dict(tick_max_cycles=reg_c["tick"]["max"], tick_p99_cycles=reg_c["tick"]["p99"],
                   mpc_max_cycles=reg_c["mpc"].get("max", 0),
                   idqp_max_cycles=reg_c["idqp"].get("max", 0),
                   est_max_cycles=reg_c["est"].get("max", 0),
                   static_bound_cycles=bound_c["static_bound_cycles"],
                   tick_max_cycles_refill1=region_report(ticks, labels,
                                                         "cycles_p1")["tick"]["max"],
                   cycle_model=dict(model="Cortex-M4 TRM classes (tools/qemu_plugin/m4_cycles.h)",
                                    refill=PLUGIN_REFILL, flash_wait_states=0),
                   regions_cycles=reg_c, bound_cycles=bound_c)
    return cyc | dict(
        machine=t.machine, real_bytes=summ["real_bytes"], ticks=len(ticks),
        tick_max_insns=reg["tick"]["max"], tick_p99_insns=reg["tick"]["p99"],
        mpc_max_insns=reg["mpc"].get("max", 0), idqp_max_insns=reg["idqp"].get("max", 0),
        est_max_insns=reg["est"].get("max", 0),
        static_bound_insns=bound["static_bound_insns"],
        stack_bytes=max(st["static_bytes"], measured), stack_static_bytes=st["static_bytes"],
        stack_measured_bytes=measured,
        ram_bytes=sz["data_bytes"] + sz["bss_bytes"] + summ["sizeof_ctrl"] + summ["sizeof_cfg"],
        ram_core_static_bytes=sz["data_bytes"] + sz["bss_bytes"],
        ctrl_state_bytes=summ["sizeof_ctrl"], cfg_bytes=summ["sizeof_cfg"],
        text_bytes=sz["text_bytes"], lib_text_bytes=sz["lib_text_bytes"],
        max_torque_diff_nm=ag["max_torque_diff_nm"],
        max_torque_diff_same_prec_nm=ag["vs_host_same_precision"]["max_nm"],
        torque_excess_same_prec_nm=ag["excess_same_precision"]["max_nm"],
        mpc_every_balance_tick=all(x.mpc_solved for x in balance),
        balance_ticks=len(balance),
        iters_hist={str(k): sum(1 for x in ticks if x.mpc_solved and x.iters == k)
                    for k in range(summ["cap"] + 1)},
        regions=reg, bound=bound, stack=st | dict(measured_bytes=measured,
                                                  painted_window_bytes=summ["paint"]),
        sizes=sz, agreement=ag)


def check_budgets(report: dict, budgets: dict) -> list[str]:
    broken = []
    for tname, lim in budgets["targets"].items():
        rep = report["targets"].get(tname)
        if rep is None:
            broken.append(f"{tname}: not measured")
            continue
        if not rep.get("mpc_every_balance_tick", False):
            broken.append(f"{tname}: the MPC was not re-solved on every BALANCE tick")
        for key, limit in lim.items():
            v = rep.get(key)
            if v is None or v > limit:
                broken.append(f"{tname}: {key} = {v} > budget {limit}")
    return broken


ROWS = [("tick_max_insns", "tick max (insns)"), ("tick_max_cycles", "tick max (cycles)"),
        ("tick_p99_insns", "tick p99 (insns)"), ("tick_p99_cycles", "tick p99 (cycles)"),
        ("static_bound_insns", "static bound (insns)"),
        ("static_bound_cycles", "static bound (cycles)"),
        ("tick_max_cycles_refill1", "  tick max, refill 1"),
        ("mpc_max_insns", "mpc max (insns)"), ("mpc_max_cycles", "mpc max (cycles)"),
        ("idqp_max_insns", "idqp max (insns)"), ("idqp_max_cycles", "idqp max (cycles)"),
        ("est_max_insns", "est max (insns)"), ("est_max_cycles", "est max (cycles)"),
        ("stack_bytes", "stack (B)"), ("stack_static_bytes", "  static .su/.ci (B)"),
        ("stack_measured_bytes", "  painted (B)"), ("ram_bytes", "RAM (B)"),
        ("text_bytes", ".text core (B)"), ("lib_text_bytes", ".text libm/libc (B)"),
        ("max_torque_diff_nm", "|tau - host f64| (N m)"),
        ("max_torque_diff_same_prec_nm", "|tau - host same| (N m)"),
        ("torque_excess_same_prec_nm", "  beyond 2x rounding envelope")]


def table(report: dict, budgets: dict) -> str:
    names = list(report["targets"])
    w = 24
    lines = [f"{'':{w}}" + "".join(f"{n:>22}" for n in names)]
    for key, title in ROWS:
        cells = []
        for n in names:
            v = report["targets"][n].get(key)
            lim = budgets["targets"].get(n, {}).get(key)
            s = "-" if v is None else f"{v:.3g}" if isinstance(v, float) else str(v)
            if lim is not None:
                s += f" {'<=' if v is not None and v <= lim else '>!'} {lim:g}"
            cells.append(f"{s:>22}")
        lines.append(f"{title:{w}}" + "".join(cells))
    for n in names:
        t = report["targets"][n]
        b = t["bound"]
        lines.append(f"{n}: worst tick at {_where(t['regions']['tick']['worst'])}; "
                     f"worst iteration {b['iter_max_insns']} insns at "
                     f"{_where(b['iter_max_at'])}; rest of tick {b['rest_max_insns']} at "
                     f"{_where(b['rest_max_at'])}; cap {b['cap']}; fit "
                     f"{(b['regression'] or {}).get('insns_per_iter')} insns/iteration")
        lines.append(f"{n}: stack path {' > '.join(t['stack']['path'])}; callees without "
                     f".su: {', '.join(t['stack']['callees_without_su']) or 'none'}")
        a = t["agreement"]
        lines.append(f"{n}: torque diff vs host double worst at {_where(a['worst'])} "
                     f"({a['vs_host_double']['ticks_over_0p1_nm']} ticks > 0.1 N m); vs the "
                     f"host build of the same precision "
                     f"{a['vs_host_same_precision']['max_nm']:.3g} N m, at most "
                     f"{a['excess_same_precision']['max_nm']:.3g} N m beyond twice the "
                     f"host's rounding envelope (envelope max "
                     f"{a['excess_same_precision']['envelope_max_nm']:.3g} N m)")
    return "\n".join(lines)


def _where(w: dict | None) -> str:
    if not w:
        return "-"
    s = f"{w['scenario']} t={w['t_s']:.3f}s"
    return s + (f" iteration {w['iteration']}" if "iteration" in w else "")


def check_pil(summary: dict, budgets: dict) -> list[str]:
    """SPEC 10's split-form budgets (budgets "pil") against `make pil`'s run.json, run by
    run: the interrupt's and the MPC task's worst cycles, and deadline misses both on the
    board's own clock (8 ns an instruction) and by the cycle model at the chip's clock
    (task_steps_over_tick_at_cpu_hz: MPC steps that with an interrupt end after the next
    tick). The board's clock runs about 1.4x faster than the model's 168 MHz, so it can show
    no miss where the chip would have many."""
    lim = budgets.get("pil", {})
    broken = []
    for name, r in summary.get("runs", {}).items():
        p = r.get("pil") or {}
        c = p.get("cycles") or {}
        vals = {"isr_max_cycles": ((c.get("isr") or {}).get("cycles") or {}).get("max"),
                "task_max_cycles": ((c.get("task") or {}).get("cycles") or {}).get("max"),
                "deadline_misses": p.get("deadline_misses"),
                "deadline_misses_at_cpu_hz": c.get("task_steps_over_tick_at_cpu_hz")}
        for key, v in vals.items():
            limit = lim.get("deadline_misses" if key.startswith("deadline") else key)
            if limit is not None and (v is None or v > limit):
                broken.append(f"pil {name}: {key} = {v} > budget {limit}")
    if not summary.get("runs"):
        broken.append("pil: no runs")
    return broken


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--corpus", type=Path, help="directory with corpus.json")
    ap.add_argument("--plugin", type=Path)
    ap.add_argument("--target", action="append", default=[],
                    help="name:machine:elf:marked_obj_dir:production_obj_dir")
    ap.add_argument("--budgets", type=Path, required=True)
    ap.add_argument("--out", type=Path)
    ap.add_argument("--timeout", type=float, default=1800.0)
    ap.add_argument("--check", type=Path, help="re-check an existing report")
    ap.add_argument("--check-pil", type=Path,
                    help="check make pil's run.json against the budgets' \"pil\" entry")
    ap.add_argument("--quiet", action="store_true", help="no table")
    ap.add_argument("--no-enforce", action="store_true",
                    help="exit 0 even when a budget is broken (the report still says so)")
    args = ap.parse_args(argv)
    budgets = json.loads(args.budgets.read_text())
    if args.check_pil:
        broken = check_pil(json.loads(args.check_pil.read_text()), budgets)
        for b in broken:
            print(f"pil: BUDGET BROKEN: {b}")
        print(f"pil: {'PASS' if not broken else 'FAIL'} (budgets {budgets.get('pil')})")
        return 1 if broken else 0
    if args.check:
        report = json.loads(args.check.read_text())
    else:
        corpus = json.loads((args.corpus / "corpus.json").read_text())
        report = dict(corpus_ticks=len(corpus["labels"]), corpus_windows=corpus["windows"],
                      corpus_meta=corpus["meta"], targets={})
        for spec in args.target:
            t = parse_target(spec)
            print(f"wcet: {t.name} on {t.machine} ...", flush=True)
            csv = args.out.parent / f"ticks_{t.name}.csv" if args.out else None
            report["targets"][t.name] = run_target(t, args.plugin, corpus, args.timeout, csv)
    broken = check_budgets(report, budgets)
    report["budgets"] = budgets["targets"]
    report["violations"] = broken
    report["pass"] = not broken
    if args.out:
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    if not args.quiet:
        print(table(report, budgets))
        for b in broken:
            print(f"wcet: BUDGET BROKEN: {b}")
    verdict = "PASS" if not broken else "FAIL" + (" (not enforced)" if args.no_enforce else "")
    print(f"wcet: {verdict} ({report['corpus_ticks']} corpus ticks)")
    return 1 if (broken and not args.no_enforce) else 0


if __name__ == "__main__":
    sys.exit(main())
