"""Side-by-side timing of the peers on random capturable states (SPEC §10).

    python -m sim_bridge.baselines.bench [--n 20] [--P 10 20] [--seed 0] [--ngd]

Every solve starts from the LQR feedback-rollout guess, v_prev = 0, cost of docs/mpc_cost.md
with the seed's modified Euler discretisation (what the seed timed). Prints one JSON object.
"""

from __future__ import annotations

import argparse
import collections
import json

import time

import numpy as np

from sim_bridge.baselines import ipopt_mpc as im
from sim_bridge.baselines import mpc_problem as mp
from sim_bridge.baselines import seed_mpc as sm


def _summary(ts: list[float]) -> dict[str, float]:
    a = np.asarray(ts) * 1e3
    if a.size == 0:
        return {"n": 0}
    return {"n": int(a.size), "median_ms": float(np.median(a)), "min_ms": float(a.min()),
            "max_ms": float(a.max())}


def bench(P: int, n: int, seed: int, with_ngd: bool) -> dict[str, object]:
    p = sm.seed_params(P=P)
    rng = np.random.default_rng(seed)
    states = [mp.sample_capturable_state(p, rng) for _ in range(n)]
    vp = np.zeros(2)
    out: dict[str, object] = {"P": P, "n_states": n}

    def run(settings: sm.SeedSettings, method: str) -> dict[str, object]:
        rs, cpu = [], []
        for s in states:
            V0 = mp.lqr_rollout_guess(p, s)  # built outside the timing, as for IPOPT
            c0 = time.process_time()
            rs.append(sm.solve(p, s, vp, V0=V0, method=method, settings=settings))
            cpu.append(time.process_time() - c0)
        good = [r.code in (sm.CODE_ZERO_COST, sm.CODE_FOOC) for r in rs]
        ok = [r for r, g in zip(rs, good) if g]
        return {
            "codes": dict(collections.Counter(r.code for r in rs)),
            "all": _summary([r.wall_s for r in rs]),
            "converged": _summary([r.wall_s for r in ok]),
            "converged_cpu": _summary([c for c, g in zip(cpu, good) if g]),
            "mean_iterations_converged": float(np.mean([r.iterations for r in ok])) if ok else None,
            "per_iteration_ms": float(np.median([r.wall_s / r.iterations * 1e3 for r in ok
                                                 if r.iterations])) if ok else None,
            "mean_cost_calls": float(np.mean([r.cost_calls for r in rs])),
        }

    out["seed_nno_backtracking"] = run(sm.SeedSettings(nno_line_search=True), "nno")
    out["seed_nno_full_step"] = run(sm.SeedSettings(), "nno")
    if with_ngd:
        out["seed_ngd"] = run(sm.SeedSettings(max_iter=1000), "ngd")
    for disc in ("euler", "zoh"):
        q = mp.MPCParams(P=P, discretisation=disc)
        solver = im.IpoptMPC(q)
        solver.solve(states[0], vp)  # first call outside the timing
        res, cpu = [], []
        for s in states:
            V0 = mp.lqr_rollout_guess(q, s)
            c0 = time.process_time()
            res.append(solver.solve(s, vp, V0=V0))
            cpu.append(time.process_time() - c0)
        out[f"ipopt_{disc}"] = {
            "success": int(sum(st.success for _, _, st in res)),
            "all": _summary([st.wall_s for _, _, st in res]),
            "all_cpu": _summary(cpu),
            "mean_iterations": float(np.mean([st.iterations for _, _, st in res])),
        }
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--n", type=int, default=20)
    ap.add_argument("--P", type=int, nargs="+", default=[20, 10])
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--ngd", action="store_true", help="also time NGD (slow)")
    a = ap.parse_args()
    print(json.dumps({f"P{P}": bench(P, a.n, a.seed, a.ngd) for P in a.P}, indent=1))


if __name__ == "__main__":
    main()
