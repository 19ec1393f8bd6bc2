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
import sys
import time
import traceback
from pathlib import Path
from typing import Any, Iterator

import numpy as np

from .runner import json_dumps, make_transport, run_scenario
from .scenario import Scenario

ERRORS = ("x_c_m", "h_m", "torso_rad")


def run_one(scn: Scenario, index: int, transport: str = "inproc", out_dir: str | None = None,
            save_runs: bool = False) -> dict[str, Any]:
    """One campaign task (module level, so process pools and dask can pickle it).

    Never raises: an exception becomes a failed run with an "error" field.
    """
    run_dir = Path(out_dir) / "runs" / f"{index:04d}" if (out_dir and save_runs) else None
    try:
        tr = make_transport(transport, scn.controller)
        try:
            r = run_scenario(scn, index, tr, run_dir, plots=False)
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
        client = Client(address, timeout="20s")
        try:
            yield client.get_executor()
        finally:
            client.close()
        return
    raise ValueError(f"executor must be 'local' or 'dask://HOST:PORT', not {spec!r}")


def run_campaign(scn: Scenario, runs: int, executor: cf.Executor, *, transport: str = "inproc",
                 out_dir: Path | None = None, save_runs: bool = False, first: int = 0,
                 progress: bool = True) -> list[dict[str, Any]]:
    """Runs first..first+runs-1 on the executor, with a tqdm bar on stderr; sorted results."""
    from tqdm import tqdm

    futs = [executor.submit(run_one, scn, i, transport, str(out_dir) if out_dir else None,
                            save_runs) for i in range(first, first + runs)]
    results = []
    fails = 0
    with tqdm(total=runs, file=sys.stderr, disable=not progress, unit="run",
              desc=scn.name or scn.kind, dynamic_ncols=True) as bar:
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
        "foot_violation_runs": sum(1 for r in good if r["foot_violations"]["tipped"]
                                   or r["foot_violations"]["slipped"]),
        "fault_runs": sum(1 for r in good if r.get("faults")),
        "mpc": {"solves": total, "break_codes": codes,
                "break_code_share": {c: v / total for c, v in codes.items()} if total else {},
                "iterations": {"mean": float(np.mean(it_mean)) if it_mean else None,
                               "max": max(it_max) if it_max else None},
                "solve_us": {"p50_median": _pct(p50, 50), "p99_max": _max(p99),
                             "max": _max(smax)}},
    }


def _fmt(x: Any, scale: float = 1.0, digits: int = 3) -> str:
    return "-" if x is None else f"{x * scale:.{digits}f}"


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
             progress: bool = True) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run a campaign; write out_dir/campaign.json and runs.jsonl; return (summary, runs)."""
    t0 = time.perf_counter()
    with make_executor(executor, workers) as ex:
        results = run_campaign(scn, runs, ex, transport=transport, out_dir=out_dir,
                               save_runs=save_runs, progress=progress)
    wall = time.perf_counter() - t0
    agg = aggregate(results)
    summary = {"scenario": scn.name or scn.kind, "kind": scn.kind, "seed": scn.seed,
               "duration_s": scn.duration_s, "executor": executor, "workers": workers,
               "transport": transport, "wall_s": round(wall, 2), **agg}
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        with open(out_dir / "runs.jsonl", "w") as f:
            for r in results:
                f.write(json_dumps({k: v for k, v in r.items() if k != "traceback"}) + "\n")
        (out_dir / "campaign.json").write_text(json_dumps(summary, indent=2) + "\n")
    return summary, results
