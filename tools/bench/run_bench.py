"""`make bench`: the core's timings beside its peers, measured in one run (SPEC section 10).

    python tools/bench/run_bench.py --out build/bench [--smoke] [--cpu N]

Steps, all in this one process on one pinned CPU (docs/bench.md):
1. random capturable states (|c^T s0| < 0.8 zeta), shared by the core and every MPC peer;
2. closed-loop MuJoCo runs with the core (Python binding), recorded as controller inputs;
3. the C harness (build/bench/<prec>/bench_core, both precisions): cold MPC solves for each
   P, replay of the recorded runs (per-tick warm MPC, ID-QP, whole tick), QP-only solves;
4. the section 5.1 Monte Carlo on the ideal ALIP (build/bench/<prec>/montecarlo);
5. peers on the same problems, wall-clock per call measured the same way here:
   seed baseline (central differences, NNO) and CasADi+IPOPT on the MPC at P = 20 and 10
   from the core's own cold-start guess; quadprog, proxsuite, OSQP and the core's QP
   (through ctypes) on the identical ID-QPs, with the largest disagreement;
6. build/bench/report.json, report.md, figures; the table is printed with the budgets.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import subprocess
import sys
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

from sim_bridge import core  # noqa: E402
from sim_bridge.baselines import mpc_problem as mp  # noqa: E402

CODES = (-2, -1, 0, 1, 2)


@dataclass(frozen=True)
class BenchSizes:
    """How much of everything to run; `smoke()` is the tiny variant of `make test`."""

    n_states: int = 200         # cold-solve states (C harness)
    reps: int = 5               # timed rounds over the states (C)
    warmup: int = 2             # untimed rounds (C)
    P_list: str = "1-20"        # horizons of the cold-solve benchmark
    rist_runs: int = 3          # recorded closed-loop runs from the RIST scenario
    run_s: float = 5.0          # length of each recorded run (s)
    replay_reps: int = 5        # replays of the recorded inputs (C)
    n_perturbed_qps: int = 500  # ID-QPs at perturbed states (Python core.idqp)
    qp_reps: int = 20           # rounds over the QPs (C)
    qp_py_reps: int = 3         # rounds over the QPs (Python peers)
    qp_py_max: int = 1500       # QPs given to the Python peers at most
    n_seed: int = 5             # seed-baseline solves per P and variant
    n_ipopt: int = 40           # IPOPT solves per P
    mc_states: int = 50         # Monte Carlo initial states per P
    mc_windows: int = 100       # Monte Carlo windows per run (5 s)
    mc_P: str = "1-20"

    @staticmethod
    def smoke() -> "BenchSizes":
        return BenchSizes(n_states=10, reps=2, warmup=1, P_list="10,20", rist_runs=1,
                          run_s=1.0, replay_reps=1, n_perturbed_qps=40, qp_reps=2,
                          qp_py_reps=1, qp_py_max=200, n_seed=1, n_ipopt=3, mc_states=3,
                          mc_windows=20, mc_P="10,20")


# Budgets of SPEC section 10 (host).
BUDGETS = {
    "mpc_cold_P20_median_us": 100.0,
    "mpc_cold_P10_median_us": 40.0,
    "mpc_warm_median_us": 10.0,
    "mpc_warm_p999_us": 30.0,
    "idqp_median_us": 3.0,
    "montecarlo_ok_frac": 0.995,
    "montecarlo_diverged": 0,
}


def pin_cpu(cpu: int | None) -> int | None:
    """Pin this process (and the tools it starts) to one CPU: the last allowed by default."""
    try:
        allowed = sorted(os.sched_getaffinity(0))
        c = allowed[-1] if cpu is None else cpu
        os.sched_setaffinity(0, {c})
        return c
    except (AttributeError, OSError):
        return None


def summary_us(ts_s: list[float] | np.ndarray) -> dict[str, float]:
    a = np.sort(np.asarray(ts_s, dtype=float)) * 1e6
    if a.size == 0:
        return {"n": 0}

    def q(p: float) -> float:  # nearest rank, as the C harness
        return float(a[min(a.size, max(1, math.ceil(p * a.size))) - 1])

    return {"n": int(a.size), "median_us": q(0.5), "mean_us": float(a.mean()),
            "min_us": float(a[0]), "p99_us": q(0.99), "p999_us": q(0.999),
            "max_us": float(a[-1])}


# ---------------------------------------------------------------- inputs for the C tools
def make_states(n: int, seed: int = 0) -> np.ndarray:
    p = mp.MPCParams()
    rng = np.random.default_rng(seed)
    return np.array([mp.sample_capturable_state(p, rng) for _ in range(n)])


def record_runs(sizes: BenchSizes, path: Path) -> dict[str, object]:
    """Closed-loop MuJoCo runs with the core, written as the controller's input stream."""
    from sim_bridge import scenario as sc
    from sim_bridge.plant import Plant

    scen = ROOT / "tests" / "scenarios"
    runs: list[tuple[str, sc.Scenario, int]] = []
    rist = sc.load(scen / "rist.toml")
    runs += [("rist", rist, i) for i in range(sizes.rist_runs)]
    # HVT draw 1: draws 0 and 2 latch the "falling" fault within 2 s with the current
    # controller (not a benchmark matter; a faulted run stops solving the MPC).
    runs.append(("hvt", sc.load(scen / "hvt.toml"), 1))
    runs.append(("push", sc.load(scen / "push.toml"), 0))
    n_ticks = int(round(sizes.run_s / 1e-3))
    info: list[dict[str, object]] = []
    with open(path, "w") as f:
        f.write("# seq t_us q(3) qd(3) h_ref th_ref enable tau_recorded(3)\n")
        for name, s, idx in runs:
            spec = s.draw(idx)
            plant = Plant(spec.plant)
            meas = plant.reset(spec.q0, spec.qd0, pushes=spec.pushes)
            ctrl = core.Controller(precision="double")
            th = s.reference.torso_rad
            # HVT: long enough to include its first height step (at 5 s), except in smoke.
            n = max(n_ticks, 6000) if name == "hvt" and sizes.run_s > 2 else n_ticks
            f.write("R\n")
            modes = []
            for k in range(n):
                t = k * 1e-3
                h = s.reference.h_at(t)
                o = ctrl.step(k + 1, k * 1000, meas.q, meas.qd, h, th, True)
                tau = list(o.tau)
                modes.append(o.mode)
                f.write(f"{k + 1} {k * 1000} " + " ".join(f"{v:.17g}" for v in meas.q) + " "
                        + " ".join(f"{v:.17g}" for v in meas.qd) + f" {h:.17g} {th:.17g} 1 "
                        + " ".join(f"{v:.17g}" for v in tau) + "\n")
                _, meas = plant.step(tau)
            info.append({"scenario": name, "draw": idx, "ticks": n,
                         "balance_frac": float(np.mean(np.array(modes) == 2)),
                         "final_mode": core.MODES[modes[-1]]})
    return {"runs": info}


def perturbed_qps(n: int, path: Path, seed: int = 7) -> int:
    """ID-QPs at random states around the stance (core.idqp exports the QP it solved)."""
    rng = np.random.default_rng(seed)
    q0 = core.stance(0.9)
    kept = 0
    with open(path, "w") as f:
        tries = 0
        while kept < n and tries < 20 * n:
            tries += 1
            q = q0 + rng.uniform(-0.15, 0.15, 3)
            qd = rng.uniform(-0.5, 0.5, 3)
            u_prev = np.array([rng.uniform(-60, 60), rng.uniform(-150, 150), rng.uniform(-60, 60)])
            r = core.idqp(q, qd, h_ref=rng.uniform(0.8, 1.0),
                          th_ref=np.pi / 2 + rng.uniform(-0.1, 0.1),
                          lc_ref=rng.uniform(-2, 2), lc_rate=rng.uniform(-20, 20),
                          ua_ref=rng.uniform(-20, 20), u_prev=u_prev)
            if r["err"] != 0 or r["flags"] != 0:
                continue
            m = len(r["d"])
            vals = np.concatenate([r["G"].ravel(), r["g"], r["C"].ravel(), r["d"]])
            f.write(f"3 {m} " + " ".join(f"{v:.17g}" for v in vals) + "\n")
            kept += 1
    return kept


def read_qps(path: Path) -> list[tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]]:
    out = []
    for line in path.read_text().splitlines():
        if not line or line.startswith("#"):
            continue
        v = [float(x) for x in line.split()]
        n, m = int(v[0]), int(v[1])
        a = np.array(v[2:])
        G = a[:n * n].reshape(n, n)
        g = a[n * n:n * n + n]
        C = a[n * n + n:n * n + n + m * n].reshape(m, n)
        d = a[n * n + n + m * n:n * n + n + m * n + m]
        out.append((G, g, C, d))
    return out


def run_tool(exe: Path, args: list[str]) -> dict[str, object]:
    out = Path(args[args.index("--out") + 1])
    subprocess.run([str(exe), *args], check=True)
    return json.loads(out.read_text())


# ---------------------------------------------------------------- MPC peers
def mpc_peers(states: np.ndarray, sizes: BenchSizes) -> dict[str, object]:
    from sim_bridge.baselines import ipopt_mpc as im
    from sim_bridge.baselines import seed_mpc as sm

    res: dict[str, object] = {}
    vp = np.zeros(2)
    for P in (20, 10):
        p = mp.MPCParams(P=P)  # the core's problem: ZOH, DCM capture form
        m = core.Mpc(horizon=P)
        if not (abs(m.zeta - p.zeta) < 1e-9 * p.zeta and np.allclose(m.Ad, p.A_d, rtol=1e-12)
                and np.allclose(m.Bd, p.B_d, rtol=1e-12)):
            raise RuntimeError("core and mpc_problem disagree on the MPC problem")
        n = max(sizes.n_ipopt, sizes.n_seed)
        guesses, core_V, core_t, core_info = [], [], [], []
        for s in states[:n]:
            V0, _ = m.solve(s, max_iter=0)  # the core's cold-start guess (bc_mpc_guess)
            guesses.append(V0)
            t0 = time.perf_counter()
            V, info = m.solve(s, max_iter=30)
            core_t.append(time.perf_counter() - t0)
            core_V.append(V)
            core_info.append(info)
        # CasADi + IPOPT, prebuilt; the first call is outside the timing.
        ip = im.IpoptMPC(p)
        ip.solve(states[0], vp, V0=guesses[0])
        ip_t, ip_dv, ip_df, ip_ok, ip_it = [], [], [], 0, []
        for i, s in enumerate(states[:sizes.n_ipopt]):
            V, f, st = ip.solve(s, vp, V0=guesses[i])
            ip_t.append(st.wall_s)
            ip_ok += int(st.success)
            ip_it.append(st.iterations)
            fc = mp.cost(p, core_V[i], s, vp)
            ip_dv.append(float(np.max(np.abs(V - core_V[i]))))
            ip_df.append(abs(f - fc) / max(1.0, abs(fc)))
        # Seed baseline: central differences, NNO; literal (full step) and with line search.
        seed_out: dict[str, object] = {}
        for name, st_ in (("nno_line_search", sm.SeedSettings(nno_line_search=True)),
                          ("nno_full_step", sm.SeedSettings())):
            ts, codes, dv = [], {c: 0 for c in CODES}, []
            for i, s in enumerate(states[:sizes.n_seed]):
                r = sm.solve(p, s, vp, V0=guesses[i], method="nno", settings=st_)
                codes[r.code] += 1
                if r.code in (0, 1, 2):
                    ts.append(r.wall_s)
                    dv.append(float(np.max(np.abs(r.V - core_V[i]))))
            seed_out[name] = {"codes": {str(k): v for k, v in codes.items()},
                              "time_converged": summary_us(ts),
                              "max_abs_dV_vs_core": max(dv) if dv else None}
        res[f"P{P}"] = {
            "core_py": {"time": summary_us(core_t),
                        "codes": {str(c): sum(i["code"] == c for i in core_info) for c in CODES}},
            "ipopt": {"time": summary_us(ip_t), "success": ip_ok, "n": len(ip_t),
                      "mean_iterations": float(np.mean(ip_it)),
                      "max_abs_dV_vs_core": max(ip_dv), "max_rel_dcost_vs_core": max(ip_df)},
            "seed": seed_out,
        }
    return res


# ---------------------------------------------------------------- QP peers
def qp_peers(qps: list, reps: int) -> dict[str, object]:
    import osqp
    import proxsuite
    import quadprog
    import scipy.sparse as sp

    def s_core(G, g, C, d):
        err, x, _, _ = core.qp_solve(G, g, C, d, max_iter=40)
        return x if err == 0 else None

    def s_quadprog(G, g, C, d):
        return quadprog.solve_qp(G, -g, C.T.copy(), d, 0)[0]

    def s_proxsuite(G, g, C, d):
        r = proxsuite.proxqp.dense.solve(H=G, g=g, C=C, l=d, u=np.full(len(d), 1e20),
                                         eps_abs=1e-10)
        return r.x

    def s_osqp(G, g, C, d):
        o = osqp.OSQP()
        o.setup(P=sp.csc_matrix(np.triu(G)), q=g, A=sp.csc_matrix(C), l=d,
                u=np.full(len(d), np.inf), eps_abs=1e-10, eps_rel=1e-10, polish=True,
                verbose=False, max_iter=200000)
        r = o.solve()
        return r.x

    solvers = {"core_py": s_core, "quadprog": s_quadprog, "proxsuite": s_proxsuite,
               "osqp": s_osqp}
    times = {k: [] for k in solvers}
    xs: dict[str, list] = {k: [None] * len(qps) for k in solvers}
    for k, fn in solvers.items():  # warm-up (imports, first-call costs)
        fn(*qps[0])
    for rep in range(reps):
        for i, qp in enumerate(qps):
            for k, fn in solvers.items():
                t0 = time.perf_counter()
                x = fn(*qp)
                times[k].append(time.perf_counter() - t0)
                if rep == 0:
                    xs[k][i] = x
    out: dict[str, object] = {"problems": len(qps), "reps": reps}
    worst = 0.0
    scale = 0.0
    for k in solvers:
        out[k] = {"time": summary_us(times[k])}
    for k in ("quadprog", "proxsuite", "osqp"):
        d = 0.0
        failed = 0
        for i in range(len(qps)):
            a, b = xs["core_py"][i], xs[k][i]
            if a is None or b is None or not np.all(np.isfinite(b)):
                failed += 1
                continue
            d = max(d, float(np.max(np.abs(a - b))))
            scale = max(scale, float(np.max(np.abs(a))))
        out[k]["max_abs_diff_vs_core"] = d
        out[k]["failed"] = failed
        worst = max(worst, d)
    out["max_solution_diff"] = worst
    out["max_abs_solution"] = scale
    out["core_failed"] = sum(x is None for x in xs["core_py"])
    return out


# ---------------------------------------------------------------- report
def _codes_frac(total: dict) -> dict[str, float]:
    n = max(1, total["calls"])
    return {k: v / n for k, v in total["codes"].items()}


def build_report(c: dict, mc: dict, peers: dict, qpp: dict, meta: dict) -> dict[str, object]:
    d, fl = c["double"], c["float"]
    rep: dict[str, object] = {"meta": meta}
    cold: dict[str, object] = {}
    for P in (20, 10):
        key = f"P{P}"
        cd = d["mpc_cold"].get(key)
        if cd is None:
            continue
        pe = peers[key]
        seed_t = pe["seed"]["nno_line_search"]["time_converged"]
        ip_t = pe["ipopt"]["time"]
        med = cd["time"]["median_us"]
        seed_ms = seed_t.get("median_us", float("nan")) * 1e-3
        cold[key] = {
            "median_us": med, "p99_us": cd["time"]["p99_us"], "p999_us": cd["time"]["p999_us"],
            "max_us": cd["time"]["max_us"], "codes": cd["codes"], "mean_iters": cd["mean_iters"],
            "filtered": {k: cd["time_min_over_reps"][k] for k in ("median_us", "p99_us", "max_us")},
            "float_median_us": fl["mpc_cold"][key]["time"]["median_us"],
            "core_python_median_us": pe["core_py"]["time"]["median_us"],
            "seed_baseline_median_ms": seed_ms,
            "ratio_vs_seed_baseline": seed_ms * 1e3 / med,
            "seed_baseline_codes": pe["seed"]["nno_line_search"]["codes"],
            "seed_full_step_codes": pe["seed"]["nno_full_step"]["codes"],
            "ipopt_median_us": ip_t["median_us"],
            "ratio_vs_ipopt": ip_t["median_us"] / med,
            "ipopt_max_abs_dV": pe["ipopt"]["max_abs_dV_vs_core"],
            "ipopt_max_rel_dcost": pe["ipopt"]["max_rel_dcost_vs_core"],
            "seed_max_abs_dV": pe["seed"]["nno_line_search"]["max_abs_dV_vs_core"],
        }
    cold["per_P"] = {k: {"median_us": v["time"]["median_us"], "p99_us": v["time"]["p99_us"],
                         "float_median_us": fl["mpc_cold"][k]["time"]["median_us"],
                         "mean_iters": v["mean_iters"], "codes": v["codes"]}
                     for k, v in d["mpc_cold"].items()}
    rep["mpc_cold"] = cold
    rd, rf = d["replay"], fl["replay"]
    fw, ft = rd["min_over_reps"]["mpc_warm"], rd["min_over_reps"]["tick"]
    rep["mpc_warm"] = {"median_us": rd["mpc_warm"]["median_us"], "p99_us": rd["mpc_warm"]["p99_us"],
                       "p999_us": rd["mpc_warm"]["p999_us"], "max_us": rd["mpc_warm"]["max_us"],
                       "filtered": {k: fw[k] for k in ("median_us", "p99_us", "p999_us", "max_us")},
                       "n": rd["mpc_warm"]["n"], "codes": rd["mpc_warm_codes"],
                       "iters_hist": rd["mpc_warm_iters_hist"],
                       "float_median_us": rf["mpc_warm"]["median_us"],
                       "float_p999_us": rf["mpc_warm"]["p999_us"]}
    rep["idqp"] = {"median_us": rd["idqp"]["median_us"], "p99_us": rd["idqp"]["p99_us"],
                   "p999_us": rd["idqp"]["p999_us"], "float_median_us": rf["idqp"]["median_us"],
                   "qp_only_recorded_median_us": d["qp"]["recorded"]["time"]["median_us"],
                   "qp_only_perturbed_median_us": d["qp"]["perturbed"]["time"]["median_us"],
                   "core_python_median_us": qpp["core_py"]["time"]["median_us"],
                   "quadprog_median_us": qpp["quadprog"]["time"]["median_us"],
                   "proxsuite_median_us": qpp["proxsuite"]["time"]["median_us"],
                   "osqp_median_us": qpp["osqp"]["time"]["median_us"],
                   "max_solution_diff": qpp["max_solution_diff"],
                   "diff_vs_core": {k: qpp[k]["max_abs_diff_vs_core"]
                                    for k in ("quadprog", "proxsuite", "osqp")},
                   "problems": qpp["problems"]}
    for k in ("quadprog", "proxsuite", "osqp"):
        rep["idqp"][f"ratio_{k}_vs_core_python"] = (qpp[k]["time"]["median_us"]
                                                   / qpp["core_py"]["time"]["median_us"])
    rep["tick"] = {"median_us": rd["tick"]["median_us"], "p99_us": rd["tick"]["p99_us"],
                   "p999_us": rd["tick"]["p999_us"], "max_us": rd["tick"]["max_us"],
                   "filtered": {k: ft[k] for k in ("median_us", "p99_us", "p999_us", "max_us")},
                   "float_median_us": rf["tick"]["median_us"],
                   "float_p999_us": rf["tick"]["p999_us"],
                   "replay_ticks": rd["ticks"], "replay_runs": rd["runs"],
                   "max_tau_diff_vs_recorded": rd["max_tau_diff_vs_recorded"]}
    mcr: dict[str, object] = {}
    for s in ("newton", "ngd"):
        tot = mc["double"][s]["total"]
        fr = _codes_frac(tot)
        mcr[s] = {"codes": fr, "diverged": tot["codes"]["-2"], "calls": tot["calls"],
                  "optimal_frac": fr["0"] + fr["1"], "ok_frac": fr["0"] + fr["1"] + fr["2"],
                  "mean_iters": tot["mean_iters"], "mean_solve_us": tot["mean_solve_us"],
                  "median_solve_us": tot["median_solve_us"], "per_iter_us": tot["per_iter_us"],
                  "float_ok_frac": sum(_codes_frac(mc["float"][s]["total"])[k]
                                       for k in ("0", "1", "2")),
                  "float_diverged": mc["float"][s]["total"]["codes"]["-2"]}
    mcr["config"] = {k: mc["double"][k] for k in ("states", "windows", "frac", "cp_form", "disc",
                                                 "max_iter", "max_iter_cold")}
    rep["montecarlo"] = mcr
    rep["budgets"] = budget_rows(rep)
    rep["note"] = ("Every ratio is measured in the same run on the same machine, one pinned "
                   "CPU: the core in the C harness, the peers' wall-clock time per call in "
                   "this Python driver, timed the same way (one clock read before and after "
                   "each call, medians over calls). Peers solve the identical problems from "
                   "the same starting guess (the core's feedback rollout).")
    return rep


def budget_rows(rep: dict) -> list[dict[str, object]]:
    rows = []

    def row(what, value, budget, unit, ok):
        rows.append({"what": what, "value": value, "budget": budget, "unit": unit,
                     "pass": bool(ok)})

    c = rep["mpc_cold"]
    if "P20" in c:
        row("MPC cold P=20 median", c["P20"]["median_us"], "<= 100", "us",
            c["P20"]["median_us"] <= BUDGETS["mpc_cold_P20_median_us"])
    if "P10" in c:
        row("MPC cold P=10 median", c["P10"]["median_us"], "<= 40", "us",
            c["P10"]["median_us"] <= BUDGETS["mpc_cold_P10_median_us"])
    w = rep["mpc_warm"]
    row("MPC warm per tick P=20 median", w["median_us"], "<= 10", "us",
        w["median_us"] <= BUDGETS["mpc_warm_median_us"])
    row("MPC warm per tick P=20 p99.9 (per-tick min over replays)", w["filtered"]["p999_us"],
        "<= 30", "us", w["filtered"]["p999_us"] <= BUDGETS["mpc_warm_p999_us"])
    row("MPC warm per tick P=20 p99.9 (raw, every sample)", w["p999_us"], "<= 30", "us",
        w["p999_us"] <= BUDGETS["mpc_warm_p999_us"])
    row("ID-QP median", rep["idqp"]["median_us"], "<= 3", "us",
        rep["idqp"]["median_us"] <= BUDGETS["idqp_median_us"])
    m = rep["montecarlo"]["newton"]
    row("Monte Carlo (Newton) codes 0/1/2", 100 * m["ok_frac"], ">= 99.5", "%",
        m["ok_frac"] >= BUDGETS["montecarlo_ok_frac"])
    row("Monte Carlo (Newton) diverged calls", m["diverged"], "0", "",
        m["diverged"] <= BUDGETS["montecarlo_diverged"])
    return rows


def markdown(rep: dict) -> str:
    L = ["# `make bench` report", "", rep["note"], "",
         f"Machine: {rep['meta']['machine']}; CPU pinned: {rep['meta']['cpu']}; "
         f"{rep['meta']['date']}.", "",
         "## Budgets (SPEC section 10, host)", "",
         "| what | measured | budget | pass |", "|---|---|---|---|"]
    for r in rep["budgets"]:
        v = r["value"]
        vs = f"{v:.3f} {r['unit']}" if isinstance(v, float) else f"{v} {r['unit']}"
        L.append(f"| {r['what']} | {vs.strip()} | {r['budget']} {r['unit']} | "
                 f"{'PASS' if r['pass'] else 'FAIL'} |")
    L += ["", "## MPC cold solve (core guess to FOOC, double; float beside)", "",
          "| P | core median us | p99 us | p99 us, per-state min | float median us "
          "| seed baseline median ms "
          "| ratio | IPOPT median us | ratio | max abs dV vs IPOPT |",
          "|" + "---|" * 10]
    for P in ("P20", "P10"):
        c = rep["mpc_cold"].get(P)
        if c:
            L.append(f"| {P[1:]} | {c['median_us']:.2f} | {c['p99_us']:.2f} | "
                     f"{c['filtered']['p99_us']:.2f} | "
                     f"{c['float_median_us']:.2f} | {c['seed_baseline_median_ms']:.1f} | "
                     f"{c['ratio_vs_seed_baseline']:.0f}x | {c['ipopt_median_us']:.0f} | "
                     f"{c['ratio_vs_ipopt']:.0f}x | {c['ipopt_max_abs_dV']:.1e} |")
    L += ["", "Seed baseline = central-difference NNO with the seed's backtracking on the "
          "Hessian step (converging variant). The literal full-step NNO codes: "
          + ", ".join(f"P{P[1:]}: {rep['mpc_cold'][P]['seed_full_step_codes']}"
                      for P in ("P20", "P10") if P in rep["mpc_cold"]) + ".", ""]
    w, t, q = rep["mpc_warm"], rep["tick"], rep["idqp"]
    L += ["## Closed loop (replayed MuJoCo runs, P = 20)", "",
          "| region | median us | p99 us | p99.9 us | max us | float median us |",
          "|---|---|---|---|---|---|",
          f"| MPC warm per tick | {w['median_us']:.2f} | {w['p99_us']:.2f} | {w['p999_us']:.2f} "
          f"| {w['max_us']:.2f} | {w['float_median_us']:.2f} |",
          f"| MPC warm, per-tick min over replays | {w['filtered']['median_us']:.2f} | "
          f"{w['filtered']['p99_us']:.2f} | {w['filtered']['p999_us']:.2f} | "
          f"{w['filtered']['max_us']:.2f} | |",
          f"| ID-QP (build + solve) | {q['median_us']:.2f} | {q['p99_us']:.2f} | "
          f"{q['p999_us']:.2f} | | {q['float_median_us']:.2f} |",
          f"| whole tick | {t['median_us']:.2f} | {t['p99_us']:.2f} | {t['p999_us']:.2f} | "
          f"{t['max_us']:.2f} | {t['float_median_us']:.2f} |",
          f"| whole tick, per-tick min over replays | {t['filtered']['median_us']:.2f} | "
          f"{t['filtered']['p99_us']:.2f} | {t['filtered']['p999_us']:.2f} | "
          f"{t['filtered']['max_us']:.2f} | |", "",
          "Raw = every timed call; per-tick min = for each tick the fastest of the replays "
          "(each replay does identical work at a tick), which removes OS preemption from the "
          "tail. The machine is shared, so raw tails above ~50 us are interference.", "",
          f"Warm solves: {w['n']}, codes {w['codes']}, iterations histogram {w['iters_hist']}.",
          "", "## ID-QP peers (identical QPs, timed per call from Python)", "",
          "| solver | median us | ratio vs core (Python) | max abs diff vs core |",
          "|---|---|---|---|",
          f"| core (ctypes) | {q['core_python_median_us']:.2f} | 1 | 0 |"]
    for k in ("quadprog", "proxsuite", "osqp"):
        L.append(f"| {k} | {q[k + '_median_us']:.2f} | {q['ratio_' + k + '_vs_core_python']:.1f}x"
                 f" | {q['diff_vs_core'][k]:.1e} |")
    L += ["", f"Core QP alone in C: recorded {q['qp_only_recorded_median_us']:.3f} us, "
          f"perturbed {q['qp_only_perturbed_median_us']:.3f} us median "
          f"({q['problems']} problems in Python).", "",
          "## Section 5.1 Monte Carlo (ideal ALIP, every MPC call, double)", "",
          "| solver | calls | -2 | -1 | 0 | 1 | 2 | codes 0/1/2 | diverged | mean iters "
          "| median solve us | float codes 0/1/2 |", "|" + "---|" * 12]
    for s in ("newton", "ngd"):
        m = rep["montecarlo"][s]
        cf = m["codes"]
        L.append(f"| {s} | {m['calls']} | " + " | ".join(f"{100 * cf[str(c)]:.2f} %" for c in CODES)
                 + f" | {100 * m['ok_frac']:.2f} % | {m['diverged']} | {m['mean_iters']:.2f} | "
                 f"{m['median_solve_us']:.2f} | {100 * m['float_ok_frac']:.2f} % |")
    cfg = rep["montecarlo"]["config"]
    L += ["", f"Config: {cfg}.", "", "Figures: fig_5_1_runtime.png, fig_5_2_codes.png, "
          "mpc_cold_vs_P.png.", ""]
    return "\n".join(L)


def figures(c: dict, mc: dict, out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = mc["double"]
    Ps = sorted(int(k) for k in d["newton"]["per_P"])
    fig, ax = plt.subplots(1, 3, figsize=(13, 3.8))
    for s, col in (("newton", "C0"), ("ngd", "C1")):
        pp = d[s]["per_P"]
        ax[0].plot(Ps, [pp[str(P)]["mean_iters"] for P in Ps], "o-", color=col, label=s)
        ax[1].plot(Ps, [pp[str(P)]["median_per_iter_us"] for P in Ps], "o-", color=col, label=s)
        ax[2].plot(Ps, [pp[str(P)]["median_solve_us"] for P in Ps], "o-", color=col, label=s)
    for a, t in zip(ax, ("mean iterations per call", "median time per iteration (us)",
                         "median time per call (us)")):
        a.set_xlabel("prediction horizon P")
        a.set_xticks([1, 5, 10, 15, 20])
        a.set_title(t)
        a.grid(alpha=0.3)
    ax[1].set_yscale("log")
    ax[2].set_yscale("log")
    ax[0].legend()
    fig.suptitle(f"Newton vs gradient descent on the ideal ALIP (cf. seed fig. 5.1), "
                 f"caps {d['max_iter']} warm / {d['max_iter_cold']} cold")
    fig.tight_layout()
    fig.savefig(out / "fig_5_1_runtime.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(1, 2, figsize=(12, 3.8), sharey=True)
    colors = {-2: "C3", -1: "C1", 0: "C2", 1: "C0", 2: "C4"}
    for a, s in zip(ax, ("newton", "ngd")):
        pp = d[s]["per_P"]
        bottom = np.zeros(len(Ps))
        for code in CODES:
            fr = np.array([pp[str(P)]["codes"][str(code)] / pp[str(P)]["calls"] for P in Ps])
            a.bar(Ps, fr, bottom=bottom, color=colors[code], label=f"code {code}")
            bottom += fr
        a.set_title(f"{s}: break codes over every MPC call")
        a.set_xticks([1, 5, 10, 15, 20])
        a.set_xlabel("prediction horizon P")
    ax[0].set_ylabel("fraction of calls")
    ax[1].legend(loc="lower right", fontsize=8)
    fig.suptitle("Break-code frequency (cf. seed fig. 5.2)")
    fig.tight_layout()
    fig.savefig(out / "fig_5_2_codes.png", dpi=110)
    plt.close(fig)

    fig, ax = plt.subplots(figsize=(6, 3.8))
    for prec, col in (("double", "C0"), ("float", "C1")):
        cc = c[prec]["mpc_cold"]
        Pk = sorted(int(k[1:]) for k in cc)
        ax.plot(Pk, [cc[f"P{P}"]["time"]["median_us"] for P in Pk], "o-", color=col,
                label=f"{prec} median")
        ax.plot(Pk, [cc[f"P{P}"]["time"]["p99_us"] for P in Pk], "x--", color=col,
                label=f"{prec} p99")
    ax.axhline(100, color="k", lw=0.8, ls=":")
    ax.axhline(40, color="k", lw=0.8, ls=":")
    ax.set_xlabel("prediction horizon P")
    ax.set_ylabel("cold solve time (us)")
    ax.set_title("Core MPC cold solve to FOOC (host)")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "mpc_cold_vs_P.png", dpi=110)
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "bench")
    ap.add_argument("--smoke", action="store_true", help="tiny sizes (make test)")
    ap.add_argument("--cpu", type=int, default=None, help="CPU to pin to (default: last)")
    ap.add_argument("--bin", type=Path, default=ROOT / "build" / "bench",
                    help="directory with <prec>/bench_core and <prec>/montecarlo")
    a = ap.parse_args(argv)
    sizes = BenchSizes.smoke() if a.smoke else BenchSizes()
    out = a.out
    out.mkdir(parents=True, exist_ok=True)
    cpu = pin_cpu(a.cpu)
    cpu_arg = ["--cpu", str(cpu)] if cpu is not None else []
    t_start = time.time()
    states = make_states(sizes.n_states)
    np.savetxt(out / "states.txt", states, fmt="%.17g", header="x_c (m) L (kg m^2/s)")
    rec = record_runs(sizes, out / "inputs.txt")
    n_pq = perturbed_qps(sizes.n_perturbed_qps, out / "qps_perturbed.txt")
    c: dict[str, dict] = {}
    mc: dict[str, dict] = {}
    for prec in ("double", "float"):
        c[prec] = run_tool(a.bin / prec / "bench_core", cpu_arg + [
            "--states", str(out / "states.txt"), "--P", sizes.P_list, "--reps", str(sizes.reps),
            "--warmup", str(sizes.warmup), "--inputs", str(out / "inputs.txt"),
            "--replay-reps", str(sizes.replay_reps), "--qps-in", str(out / "qps_perturbed.txt"),
            "--qps-out", str(out / f"qps_recorded_{prec}.txt"), "--qp-reps", str(sizes.qp_reps),
            "--out", str(out / f"core_{prec}.json")])
        mc[prec] = run_tool(a.bin / prec / "montecarlo", cpu_arg + [
            "--states", str(sizes.mc_states), "--windows", str(sizes.mc_windows),
            "--P", sizes.mc_P, "--out", str(out / f"montecarlo_{prec}.json")])
    peers = mpc_peers(states, sizes)
    qps = read_qps(out / "qps_recorded_double.txt") + read_qps(out / "qps_perturbed.txt")
    if len(qps) > sizes.qp_py_max:
        idx = np.linspace(0, len(qps) - 1, sizes.qp_py_max).astype(int)
        qps = [qps[i] for i in idx]
    qpp = qp_peers(qps, sizes.qp_py_reps)
    meta = {"machine": f"{platform.machine()} {platform.processor() or ''} "
                       f"{os.cpu_count()} CPUs, Python {platform.python_version()}".strip(),
            "cpu": cpu, "date": time.strftime("%Y-%m-%d %H:%M:%S"), "smoke": a.smoke,
            "sizes": asdict(sizes), "recorded": rec, "perturbed_qps": n_pq,
            "seconds": None}
    rep = build_report(c, mc, peers, qpp, meta)
    rep["raw"] = {"core": c, "montecarlo_totals": {p: {s: mc[p][s]["total"]
                                                       for s in ("newton", "ngd")} for p in mc},
                  "mpc_peers": peers, "qp_peers": qpp}
    rep["meta"]["seconds"] = round(time.time() - t_start, 1)
    figures(c, mc, out)
    (out / "report.json").write_text(json.dumps(rep, indent=1))
    md = markdown(rep)
    (out / "report.md").write_text(md)
    print(md)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
