"""Campaigns: many runs of one scenario behind a concurrent.futures Executor.

Run i is `scenario.draw(i)` (initial state and, with randomize, the plant from the
scenario's seed and i), so `python -m sim_bridge run SCN --seed i` repeats run i of a
campaign alone; `failing_seeds` lists those indices.

Executors (`make_executor`):
  "local"            ProcessPoolExecutor(workers)
  "dask://HOST:PORT" a dask.distributed scheduler: Client(address).get_executor(); the
                     workers need this package importable and the core libraries built.
Each task builds its own transport, so nothing but the Scenario and an index is sent.

Aggregates (`aggregate`): success rate and failing indices; worst final and after-settle
errors; settle-time min/median/p95/max; the MPC break-code histogram summed over all
runs; solve times: median of the per-run p50, max of the per-run p99 and max (the per-tick
series stay in the runs).
"""
from __future__ import annotations

import concurrent.futures as cf
import contextlib
import dataclasses
import math
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .runner import json_dumps, make_transport, run_scenario
from .scenario import Scenario

ERRORS = ("x_c_m", "h_m", "torso_rad")


class ExecutorUnavailable(RuntimeError):
    """The requested executor cannot be reached or built."""


def run_one(scn: Scenario, index: int, transport: str = "inproc", out_dir: str | None = None,
            save_runs: bool = False, oracle_model: bool = False) -> dict[str, Any]:
    """One campaign task (module level, so process pools and dask can pickle it).

    Never raises: an exception becomes a failed run with an "error" field.
    """
    run_dir = Path(out_dir) / "runs" / f"{index:04d}" if (out_dir and save_runs) else None
    try:
        tr = make_transport(transport, scn.controller)
        try:
            r = run_scenario(scn, index, tr, run_dir, plots=False, oracle_model=oracle_model)
        finally:
            tr.close()
    except Exception as e:  # noqa: BLE001 - reported per run, the campaign goes on
        r = {"success": False, "run_index": index, "seed": scn.seed,
             "error": f"{type(e).__name__}: {e}", "traceback": traceback.format_exc()[-2000:]}
    return r


@contextlib.contextmanager
def make_executor(spec: str, workers: int) -> Iterator[cf.Executor]:
    """An Executor from "local" or "dask://HOST:PORT" (closed on exit)."""
    if spec == "local":
        with cf.ProcessPoolExecutor(max_workers=max(1, workers)) as ex:
            yield ex
        return
    if spec.startswith("dask://") or spec.startswith("tcp://"):
        from dask.distributed import Client

        address = "tcp://" + spec.split("://", 1)[1]
        try:
            client = Client(address, timeout="20s")
        except (OSError, TimeoutError) as e:
            raise ExecutorUnavailable(f"cannot reach the dask scheduler at {address}: {e}") \
                from None
        try:
            yield client.get_executor()
        finally:
            client.close()
        return
    raise ValueError(f"executor must be 'local' or 'dask://HOST:PORT', not {spec!r}")


def run_campaign(scn: Scenario, runs: int, executor: cf.Executor, *, transport: str = "inproc",
                 out_dir: Path | None = None, save_runs: bool = False, first: int = 0,
                 progress: bool = True, oracle_model: bool = False) -> list[dict[str, Any]]:
    """Runs first..first+runs-1 on the executor, with a tqdm bar on stderr; sorted results."""
    from tqdm import tqdm

    futs = [executor.submit(run_one, scn, i, transport, str(out_dir) if out_dir else None,
                            save_runs, oracle_model) for i in range(first, first + runs)]
    results = []
    fails = 0
    tty = sys.stderr.isatty()
    with tqdm(total=runs, file=sys.stderr, disable=not progress, unit="run",
              desc=scn.name or scn.kind, dynamic_ncols=True,
              mininterval=0.1 if tty else 10.0) as bar:          # a log: fewer updates
        for f in cf.as_completed(futs):
            r = f.result()
            results.append(r)
            fails += not r.get("success", False)
            bar.set_postfix(failed=fails, refresh=False)
            bar.update(1)
    return sorted(results, key=lambda r: r.get("run_index", 0))


def _pct(x: list[float], q: float) -> float | None:
    return float(np.percentile(x, q)) if x else None


def _max(x: list[float]) -> float | None:
    return float(max(x)) if x else None


# Bands of the real capture point at the release (m). Nominal RIST from seed 6's starts
# passes every start below 90 mm, 14 of 16 at 90-110 and 1 of 17 beyond
# (docs/firmware.md "How far estimation can go").
CP0_BANDS = (0.0, 0.05, 0.07, 0.09, 0.11, math.inf)


def by_initial_capture_point(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Runs, passes and clean runs per band of |initial_capture_point_m| (CP0_BANDS)."""
    out = []
    for lo, hi in zip(CP0_BANDS[:-1], CP0_BANDS[1:]):
        rs = [r for r in results if r.get("initial_capture_point_m") is not None
              and lo <= abs(r["initial_capture_point_m"]) < hi]
        out.append({"lo_m": lo, "hi_m": None if math.isinf(hi) else hi, "runs": len(rs),
                    "successes": sum(1 for r in rs if r.get("success")),
                    "clean_runs": sum(1 for r in rs if r.get("clean"))})
    return out


def aggregate(results: list[dict[str, Any]]) -> dict[str, Any]:
    """Campaign statistics (see the module docstring) from the per-run JSONs."""
    n = len(results)
    ok = [r for r in results if r.get("success")]
    failing = [int(r.get("run_index", -1)) for r in results if not r.get("success")]
    errored = [int(r.get("run_index", -1)) for r in results if "error" in r]
    good = [r for r in results if "error" not in r]
    worst_final = {k: _max([r["final_error"][k] for r in good
                            if r["final_error"].get(k) is not None]) for k in ERRORS}
    settled = [r for r in good if r.get("max_error_after_settle")]
    worst_after = {k: _max([r["max_error_after_settle"][k] for r in settled
                            if r["max_error_after_settle"].get(k) is not None]) for k in ERRORS}
    st = [r["settle_time_s"] for r in good if r.get("settle_time_s") is not None]
    codes: dict[str, int] = {}
    for r in good:
        for c, cnt in r["mpc"]["break_codes"].items():
            codes[c] = codes.get(c, 0) + int(cnt)
    codes = dict(sorted(codes.items(), key=lambda kv: int(kv[0])))
    total = sum(codes.values())
    p50 = [r["mpc"]["solve_us"]["p50"] for r in good if r["mpc"]["solve_us"]["p50"] is not None]
    p99 = [r["mpc"]["solve_us"]["p99"] for r in good if r["mpc"]["solve_us"]["p99"] is not None]
    smax = [r["mpc"]["solve_us"]["max"] for r in good if r["mpc"]["solve_us"]["max"] is not None]
    it_max = [r["mpc"]["iterations"]["max"] for r in good
              if r["mpc"]["iterations"]["max"] is not None]
    it_mean = [r["mpc"]["iterations"]["mean"] for r in good
               if r["mpc"]["iterations"]["mean"] is not None]
    foot = [int(r.get("run_index", -1)) for r in good
            if r["foot_violations"]["tipped"] or r["foot_violations"]["slipped"]]
    clean = [r for r in good if r.get("clean")]
    return {
        "runs": n,
        "successes": len(ok),
        "success_rate": (len(ok) / n) if n else None,
        "failing_seeds": failing,
        "errored_seeds": errored,
        "never_settled": sum(1 for r in good if r.get("settle_time_s") is None),
        "worst_final_error": worst_final,
        "worst_error_after_settle": worst_after,
        "settle_time_s": {"min": min(st) if st else None, "median": _pct(st, 50),
                          "p95": _pct(st, 95), "max": _max(st)},
        "max_abs_torque_nm": [_max([r["max_abs_torque_nm"][j] for r in good]) for j in range(3)],
        "joint_limit_runs": sum(1 for r in good if r.get("joint_limit_hits")),
        "branch_flip_runs": sum(1 for r in good if r.get("branch_flip")),
        "foot_violation_runs": len(foot),
        "foot_violation_seeds": foot,
        "clean_runs": len(clean),
        "clean_rate": (len(clean) / n) if n else None,
        "criteria": sorted({r["criteria"]["set"] for r in good if "criteria" in r}),
        "fault_runs": sum(1 for r in good if r.get("faults")),
        "by_initial_capture_point": by_initial_capture_point(good),
        "mpc": {"solves": total, "break_codes": codes,
                "break_code_share": {c: v / total for c, v in codes.items()} if total else {},
                "iterations": {"mean": float(np.mean(it_mean)) if it_mean else None,
                               "max": max(it_max) if it_max else None},
                "solve_us": {"p50_median": _pct(p50, 50), "p99_max": _max(p99),
                             "max": _max(smax)}},
    }


def _fmt(x: Any, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if x is None else f"{x * scale:.{digits}f}"


def _band(b: dict[str, Any]) -> str:
    hi = "" if b["hi_m"] is None else f"{1e3 * b['hi_m']:.0f}"
    return f"{1e3 * b['lo_m']:.0f}-{hi} mm {b['successes']}/{b['clean_runs']}/{b['runs']}"


def summary_table(name: str, agg: dict[str, Any], wall_s: float | None = None) -> str:
    """A plain-text summary of `aggregate` output."""
    a = agg
    st = a["settle_time_s"]
    wf, wa = a["worst_final_error"], a["worst_error_after_settle"]
    m = a["mpc"]
    codes = "  ".join(f"{c}:{v}" for c, v in m["break_codes"].items()) or "-"
    rate = "-" if a["success_rate"] is None else f"{100 * a['success_rate']:.1f} %"
    fs = a["failing_seeds"]
    fs_s = ", ".join(map(str, fs[:20])) + (" ..." if len(fs) > 20 else "") if fs else "none"
    rows = [
        ("scenario", name),
        ("runs", f"{a['runs']}" + (f" in {wall_s:.1f} s" if wall_s is not None else "")),
        ("success rate", f"{rate} ({a['successes']}/{a['runs']})"),
        ("failing seeds", fs_s),
        ("clean rate (no fall, foot, limit, fault, flip)",
         "-" if a.get("clean_rate") is None else
         f"{100 * a['clean_rate']:.1f} % ({a['clean_runs']}/{a['runs']})"),
        ("foot-violation runs", f"{a['foot_violation_runs']}" + (
            f" ({', '.join(map(str, a['foot_violation_seeds'][:20]))}"
            f"{' ...' if len(a['foot_violation_seeds']) > 20 else ''})"
            if a.get("foot_violation_seeds") else "")),
        ("criteria", ", ".join(a.get("criteria") or ["-"])
         + ("; oracle model: the height check is the nominal model's, which the controller "
            "was not given (read the clean rate)" if a.get("oracle_model") else "")),
        ("pass/clean/runs by real |cp| at release",
         "  ".join(_band(b) for b in a.get("by_initial_capture_point", []) if b["runs"]) or "-"),
        ("worst final |x_c| / |h-h_ref| / |torso|",
         f"{_fmt(wf['x_c_m'], 1e3, 2)} mm / {_fmt(wf['h_m'], 1e3, 2)} mm / "
         f"{_fmt(wf['torso_rad'], 1, 4)} rad"),
        ("worst after settle", f"{_fmt(wa['x_c_m'], 1e3, 2)} mm / {_fmt(wa['h_m'], 1e3, 2)} mm"
                               f" / {_fmt(wa['torso_rad'], 1, 4)} rad"),
        ("settle time min/median/p95/max",
         f"{_fmt(st['min'])} / {_fmt(st['median'])} / {_fmt(st['p95'])} / {_fmt(st['max'])} s"
         f" ({a['never_settled']} never)"),
        ("max |tau| ankle/knee/hip", " / ".join(_fmt(x, 1, 1) for x in a["max_abs_torque_nm"])
         + " N m"),
        ("runs with limit/flip/foot/fault",
         f"{a['joint_limit_runs']} / {a['branch_flip_runs']} / {a['foot_violation_runs']} / "
         f"{a['fault_runs']}"),
        ("MPC break codes", codes),
        ("MPC iterations mean/max", f"{_fmt(m['iterations']['mean'], 1, 2)} / "
                                    f"{m['iterations']['max']}"),
        ("step time p50 (median) / p99 (max) / max",
         f"{_fmt(m['solve_us']['p50_median'], 1, 1)} / {_fmt(m['solve_us']['p99_max'], 1, 1)}"
         f" / {_fmt(m['solve_us']['max'], 1, 1)} us"),
    ]
    w = max(len(k) for k, _ in rows)
    line = "-" * (w + 40)
    return "\n".join([line] + [f"{k:<{w}}  {v}" for k, v in rows] + [line])


def campaign(scn: Scenario, runs: int, *, workers: int = 2, executor: str = "local",
             transport: str = "inproc", out_dir: Path | None = None, save_runs: bool = False,
             progress: bool = True, oracle_model: bool = False,
             first: int = 0) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run a campaign; write out_dir/campaign.json and runs.jsonl; return (summary, runs).

    oracle_model: every run's controller is told its plant's masses and lengths
    (runner.tell_plant_model), a diagnostic recorded in the summary.
    """
    t0 = time.perf_counter()
    with make_executor(executor, workers) as ex:
        results = run_campaign(scn, runs, ex, transport=transport, out_dir=out_dir,
                               save_runs=save_runs, progress=progress, first=first,
                               oracle_model=oracle_model)
    wall = time.perf_counter() - t0
    agg = aggregate(results)
    summary = {"scenario": scn.name or scn.kind, "kind": scn.kind, "seed": scn.seed,
               "duration_s": scn.duration_s, "executor": executor, "workers": workers,
               "transport": transport, "first": first, "oracle_model": oracle_model,
               "wall_s": round(wall, 2), **agg}
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        with open(out_dir / "runs.jsonl", "w") as f:
            for r in results:
                f.write(json_dumps({k: v for k, v in r.items() if k != "traceback"}) + "\n")
        (out_dir / "campaign.json").write_text(json_dumps(summary, indent=2) + "\n")
    return summary, results


# ---------------------------------------------------------------- push sweep
PUSH_DEFAULT = {"t_s": 1.0, "duration_s": 0.02, "body": "torso"}
ANKLE_M, ANKLE_Z, ANKLE_DMAX = 40.0, 0.9, 0.1       # SPEC 9: analytic ankle-strategy bound


def push_height(body: str = "torso") -> float:
    """Height (m) of a body's COM at the nominal stance of the nominal plant."""
    import mujoco

    from .plant import NOMINAL_Q, Plant

    p = Plant()
    p.reset(NOMINAL_Q)
    mujoco.mj_forward(p.model, p.data)
    return float(p.data.xipos[p.body_ids[body], 2])


def ankle_bound_ns(h_push: float, g: float = 9.81) -> float:
    """J = m z omega d_max / h_push, omega = sqrt(g / z) (N s)."""
    return ANKLE_M * ANKLE_Z * float(np.sqrt(g / ANKLE_Z)) * ANKLE_DMAX / h_push


def push_template(scn: Scenario) -> dict[str, Any]:
    """The sweep's push: timing and body from the scenario's first [[push]], else defaults."""
    if scn.pushes:
        p = scn.pushes[0]
        return {"t_s": p.t_s, "duration_s": p.duration_s, "body": p.body}
    return dict(PUSH_DEFAULT)


def probe_push(scn: Scenario, impulse_ns: float, direction: int,
               transport: str = "inproc") -> dict[str, Any]:
    """One run with a single push of |impulse_ns| along direction (+1/-1); compact result."""
    from .scenario import Push

    tpl = push_template(scn)
    push = Push(t_s=tpl["t_s"], force_n=impulse_ns / tpl["duration_s"],
                duration_s=tpl["duration_s"], body=tpl["body"], direction=direction)
    s = dataclasses.replace(scn, kind="push", pushes=(push,))
    tr = make_transport(transport, s.controller)
    try:
        r = run_scenario(s, 0, tr, None, plots=False, stop_on_fail=True)
    finally:
        tr.close()
    return {"impulse_ns": direction * impulse_ns, "recovered": bool(r["success"]),
            "recovery_time_s": r.get("recovery_time_s"), "faults": r["faults"],
            "foot_violations": r["foot_violations"], "joint_limit_hits": r["joint_limit_hits"],
            "branch_flip": r["branch_flip"], "stopped_early_s": r["ticks"] * 1e-3
            if r["stopped_early"] else None}


def bisect_push(scn: Scenario, direction: int, *, start_ns: float, iters: int = 8,
                max_ns: float = 400.0, transport: str = "inproc") -> dict[str, Any]:
    """Largest recovered impulse along direction: grow from start_ns (x2) until a probe
    fails, then bisect `iters` times. 0 is taken as recovered (the unpushed case)."""
    probes = []
    lo, hi = 0.0, None
    j = start_ns
    while j <= max_ns:
        pr = probe_push(scn, j, direction, transport)
        probes.append(pr)
        if not pr["recovered"]:
            hi = j
            break
        lo, j = j, 2.0 * j
    if hi is None:
        return {"direction": direction, "impulse_ns": lo, "bracket_ns": [lo, None],
                "probes": probes, "note": f"recovered up to max_ns = {max_ns:g}"}
    for _ in range(iters):
        mid = 0.5 * (lo + hi)
        pr = probe_push(scn, mid, direction, transport)
        probes.append(pr)
        if pr["recovered"]:
            lo = mid
        else:
            hi = mid
    return {"direction": direction, "impulse_ns": lo, "bracket_ns": [lo, hi], "probes": probes}


def physical_limit(path: Path) -> dict[str, float] | None:
    """build/physical_limit.json of tools/physical_limit.py (keys limit_pos_ns, limit_neg_ns)."""
    import json

    if not path.exists():
        return None
    d = json.loads(path.read_text())
    try:
        return {"pos": abs(float(d["limit_pos_ns"])), "neg": abs(float(d["limit_neg_ns"]))}
    except (KeyError, TypeError, ValueError):
        return None


def push_sweep(scn: Scenario, *, iters: int = 8, start_ns: float | None = None,
               max_ns: float = 400.0, workers: int = 2, executor: str = "local",
               transport: str = "inproc", limit_path: Path | None = None,
               out_dir: Path | None = None) -> dict[str, Any]:
    """Both directions in parallel on the executor; the sweep JSON."""
    tpl = push_template(scn)
    h = push_height(tpl["body"])
    bound = ankle_bound_ns(h)
    start = bound if start_ns is None else start_ns
    t0 = time.perf_counter()
    with make_executor(executor, workers) as ex:
        futs = {d: ex.submit(bisect_push, scn, d, start_ns=start, iters=iters, max_ns=max_ns,
                             transport=transport) for d in (1, -1)}
        res = {d: f.result() for d, f in futs.items()}
    out: dict[str, Any] = {
        "scenario": scn.name or scn.kind, "push": tpl, "iterations": iters,
        "impulse_pos_ns": res[1]["impulse_ns"], "impulse_neg_ns": res[-1]["impulse_ns"],
        "bracket_pos_ns": res[1]["bracket_ns"], "bracket_neg_ns": res[-1]["bracket_ns"],
        "h_push_m": h, "ankle_bound_ns": bound,
        "ankle_ratio_pos": res[1]["impulse_ns"] / bound,
        "ankle_ratio_neg": res[-1]["impulse_ns"] / bound,
        "physical_limit_pos_ns": None, "physical_limit_neg_ns": None,
        "ratio_pos": None, "ratio_neg": None,
        "probes": {"pos": res[1]["probes"], "neg": res[-1]["probes"]},
        "wall_s": round(time.perf_counter() - t0, 2),
    }
    lim = physical_limit(limit_path) if limit_path is not None else None
    if lim:
        out.update(physical_limit_pos_ns=lim["pos"], physical_limit_neg_ns=lim["neg"],
                   ratio_pos=out["impulse_pos_ns"] / lim["pos"] if lim["pos"] else None,
                   ratio_neg=out["impulse_neg_ns"] / lim["neg"] if lim["neg"] else None)
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        (out_dir / "push_sweep.json").write_text(json_dumps(out, indent=2) + "\n")
    return out


def push_table(s: dict[str, Any]) -> str:
    def r(x: Any) -> str:
        return "-" if x is None else f"{x:.3f}"
    lines = [f"push sweep: {s['push']['duration_s']:g} s at the {s['push']['body']} COM "
             f"(h = {s['h_push_m']:.4f} m), {s['iterations']} bisection steps",
             f"{'direction':<10} {'impulse N s':>12} {'bracket':>20} {'/ ankle bound':>14} "
             f"{'physical limit':>15} {'ratio':>7}"]
    for key, name in (("pos", "+x"), ("neg", "-x")):
        b = s[f"bracket_{key}_ns"]
        br = f"[{b[0]:.3f}, {'-' if b[1] is None else f'{b[1]:.3f}'}]"
        lines.append(f"{name:<10} {s[f'impulse_{key}_ns']:>12.3f} {br:>20} "
                     f"{s[f'ankle_ratio_{key}']:>14.3f} {r(s[f'physical_limit_{key}_ns']):>15} "
                     f"{r(s[f'ratio_{key}']):>7}")
    lines.append(f"ankle-strategy bound J = m z omega d_max / h_push = {s['ankle_bound_ns']:.3f}"
                 f" N s")
    if s["physical_limit_pos_ns"] is None:
        lines.append("physical limit: build/physical_limit.json not found "
                     "(python tools/physical_limit.py --json build/physical_limit.json)")
    return "\n".join(lines)
