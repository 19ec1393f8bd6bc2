"""Run metrics: pure functions from a run's time series (run.npz arrays) to the run JSON.

`summarize(run, kind)` takes the arrays named in sim_bridge.plant's docstring (only t, com,
torso, h_ref, torso_ref, tau, limit_hit, branch_flip, tipped, slipped are required; the
controller and push columns are used when present) and returns a JSON-ready dict:

    kind, success, settle_time_s, final_error{x_c_m, h_m, torso_rad},
    max_error_after_settle{...} (null if never settled), max_abs_torque_nm[3],
    torque_over_limit (ticks), joint_limit_hits (ticks with any joint at a limit),
    joint_limit_hits_per_joint[3], branch_flip, foot_violations{tipped, slipped},
    faults (OR of the controller's fault bits), impulse_ns (null without a push),
    mpc{solves, break_codes{code: count}, iterations{mean, max}, solve_us{p50, p99, max}},
  and by kind:
    rist: checks{...}
    hvt:  steps[{t_s, h_from_m, h_to_m, overshoot_m, overshoot_pct, settle_s, ok,
           judged_with_next}]
    edt/push: recovered, recovery_time_s (after the end of the last push)

Pass criteria (SPEC section 9; tolerances in `Criteria`):
    "settled" at a tick: |x_c| < 5 mm, |h - h_ref| < 5 mm, |torso - torso_ref| < 0.01 rad.
    settle_time_s: the first tick from which it stays settled to the end (null if never).
    clean run: no joint-limit tick, no |tau| > tau_max, no tipped/slipped step, no branch
    flip (q2 <= 0), no controller fault bit.
    rist: clean and settle_time_s <= 3 s.
    hvt:  clean; in each constant-h_ref segment, from its start + 2 s (+ 3 s for the first,
          RIST-style segment) to its end, |h - h_ref| and the torso error stay in tolerance.
          A first segment shorter than 3 s is judged with the next step's criteria
          ("judged_with_next").
    edt, push: recovered = clean and settled no later than 3 s after the last push ends.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Any, Mapping, Sequence

import numpy as np


@dataclass(frozen=True)
class Criteria:
    tol_x_m: float = 5e-3
    tol_h_m: float = 5e-3
    tol_torso_rad: float = 0.01
    rist_window_s: float = 3.0
    hvt_window_s: float = 2.0
    recover_window_s: float = 3.0
    tau_max_nm: float = 250.0
    tau_tol_nm: float = 1e-9
    mismatch_window_s: float = 5.0      # RIST-style settle window on a mismatched plant


def _f(x: Any) -> float | None:
    x = float(x)
    return x if np.isfinite(x) else None


def errors(run: Mapping[str, np.ndarray], mismatch: bool = False) -> dict[str, np.ndarray]:
    """Signed error series: x_c, h - h_ref, torso - torso_ref (true, world frame).

    mismatch: the height is the one the nominal model computes from the true joint angles
    (`com_model`), since no controller can know the real link lengths; the true height
    error is then `h_true_m`, reported and not judged."""
    com = np.asarray(run["com"], dtype=float)
    t = np.asarray(run["t"], dtype=float)
    h_ref = np.broadcast_to(np.asarray(run.get("h_ref", 0.9), dtype=float), t.shape)
    th_ref = np.broadcast_to(np.asarray(run.get("torso_ref", np.pi / 2), dtype=float), t.shape)
    out = {"x_c_m": com[:, 0], "h_m": com[:, 1] - h_ref,
           "torso_rad": np.asarray(run["torso"], dtype=float) - th_ref}
    if mismatch:
        if "com_model" not in run:
            raise ValueError("a mismatched plant's run needs the com_model column")
        out["h_true_m"] = out["h_m"]
        out["h_m"] = np.asarray(run["com_model"], dtype=float)[:, 1] - h_ref
    return out


def settle_index(ok: np.ndarray) -> int | None:
    """First index from which ok holds to the end; None if the last sample is not ok."""
    ok = np.asarray(ok, dtype=bool)
    if ok.size == 0 or not ok[-1]:
        return None
    bad = np.flatnonzero(~ok)
    return 0 if bad.size == 0 else int(bad[-1]) + 1


def mpc_stats(run: Mapping[str, np.ndarray]) -> dict[str, Any]:
    out: dict[str, Any] = {"solves": 0, "break_codes": {}, "iterations": {"mean": None,
                                                                         "max": None},
                           "solve_us": {"p50": None, "p99": None, "max": None}}
    if "mpc_code" in run:
        solved = np.asarray(run.get("mpc_solved", np.ones(len(run["mpc_code"]), bool)), bool)
        codes = np.asarray(run["mpc_code"])[solved].astype(int)
        out["solves"] = int(solved.sum())
        vals, counts = np.unique(codes, return_counts=True)
        out["break_codes"] = {str(int(v)): int(c) for v, c in zip(vals, counts)}
        if "mpc_iters" in run and solved.any():
            it = np.asarray(run["mpc_iters"])[solved].astype(float)
            out["iterations"] = {"mean": _f(it.mean()), "max": int(it.max())}
    if "solve_us" in run and len(run["solve_us"]):
        s = np.asarray(run["solve_us"], dtype=float)
        out["solve_us"] = {"p50": _f(np.percentile(s, 50)), "p99": _f(np.percentile(s, 99)),
                           "max": _f(s.max())}
    return out


def hvt_steps(t: np.ndarray, h: np.ndarray, h_ref: np.ndarray, torso_err: np.ndarray,
              c: Criteria) -> list[dict[str, Any]]:
    """One entry per constant-h_ref segment (the first is the RIST-style start)."""
    change = np.flatnonzero(np.diff(h_ref) != 0) + 1
    starts = np.concatenate([[0], change])
    ends = np.concatenate([change, [len(t)]])
    out = []
    for j, (s, e) in enumerate(zip(starts, ends)):
        href = float(h_ref[s])
        hfrom = float(h_ref[s - 1]) if s > 0 else None
        window = c.rist_window_s if j == 0 else c.hvt_window_s
        ok_tick = (np.abs(h[s:e] - href) < c.tol_h_m) & (np.abs(torso_err[s:e]) < c.tol_torso_rad)
        later = t[s:e] >= t[s] + window - 1e-9
        ok = bool(later.any() and ok_tick[later].all())
        k = settle_index(ok_tick)
        entry: dict[str, Any] = {"t_s": _f(t[s]), "h_from_m": hfrom, "h_to_m": href,
                                 "settle_s": None if k is None else _f(t[s + k] - t[s]),
                                 "ok": ok, "overshoot_m": None, "overshoot_pct": None}
        if hfrom is not None and href != hfrom:
            sgn = np.sign(href - hfrom)
            ov = max(0.0, float(np.max(sgn * (h[s:e] - href))))
            entry["overshoot_m"] = ov
            entry["overshoot_pct"] = 100.0 * ov / abs(href - hfrom)
        entry["judged_with_next"] = False
        out.append(entry)
    # A first step at or before the start's window leaves the start segment no samples
    # of its own: it is judged with the next step's criteria (its window after the step).
    if len(out) > 1 and not np.any(t[:ends[0]] >= t[0] + c.rist_window_s - 1e-9):
        out[0]["ok"] = out[1]["ok"]
        out[0]["judged_with_next"] = True
    return out


def summarize(run: Mapping[str, np.ndarray], kind: str,
              criteria: Criteria | None = None,
              mismatch: Sequence[str] = ()) -> dict[str, Any]:
    """The run JSON (see the module docstring) from the run arrays.

    mismatch: the [plant] keys that differ from the nominal plant; when any does, the
    mismatch criteria apply (SPEC section 9): heights from the nominal model of the true
    joint angles, and a RIST-style start settles within `mismatch_window_s`."""
    c = criteria or Criteria()
    mismatch = list(mismatch)
    if mismatch:
        c = replace(c, rist_window_s=c.mismatch_window_s)
    if kind not in ("rist", "hvt", "edt", "push"):
        raise ValueError(f"unknown scenario kind {kind!r}")
    t = np.asarray(run["t"], dtype=float)
    n = len(t)
    dt = float(run["dt"]) if "dt" in run else (float(t[1] - t[0]) if n > 1 else 1e-3)
    err = errors(run, bool(mismatch))
    ok = ((np.abs(err["x_c_m"]) < c.tol_x_m) & (np.abs(err["h_m"]) < c.tol_h_m)
          & (np.abs(err["torso_rad"]) < c.tol_torso_rad))
    k = settle_index(ok)
    settle_t = None if k is None else (float(t[k]) if k < n else float(t[-1]))

    tau = np.asarray(run["tau"], dtype=float).reshape(n, 3)
    tau_max = np.broadcast_to(np.asarray(run.get("tau_max", c.tau_max_nm), dtype=float), (3,))
    over = int(np.any(np.abs(tau) > tau_max + c.tau_tol_nm, axis=1).sum())
    limit = np.asarray(run["limit_hit"], dtype=bool).reshape(n, 3)
    flip = bool(np.any(run["branch_flip"]))
    tipped = int(np.sum(run["tipped"]))
    slipped = int(np.sum(run["slipped"]))
    faults = int(np.bitwise_or.reduce(np.asarray(run["faults"], dtype=np.int64))) \
        if "faults" in run and n else 0
    clean = (over == 0 and not limit.any() and not flip and tipped == 0 and slipped == 0
             and faults == 0)

    push = np.asarray(run.get("push_force", np.zeros(n)), dtype=float)
    has_push = bool(np.any(push != 0))
    out: dict[str, Any] = {
        "kind": kind,
        "success": False,
        "criteria": {"set": "mismatch" if mismatch else "nominal", "plant_keys": mismatch,
                     "settle_window_s": c.rist_window_s,
                     "height": "nominal model from the true joint angles" if mismatch
                     else "true COM"},
        "settle_time_s": settle_t,
        "final_error": {key: _f(abs(v[-1])) for key, v in err.items()},
        "max_error_after_settle": None if k is None else
        {key: _f(np.max(np.abs(v[k:]))) if k < n else 0.0 for key, v in err.items()},
        "max_error": {key: _f(np.max(np.abs(v))) for key, v in err.items()},
        "max_abs_torque_nm": [_f(x) for x in np.max(np.abs(tau), axis=0)],
        "torque_over_limit": over,
        "joint_limit_hits": int(limit.any(axis=1).sum()),
        "joint_limit_hits_per_joint": [int(x) for x in limit.sum(axis=0)],
        "branch_flip": flip,
        "foot_violations": {"tipped": tipped, "slipped": slipped},
        "clean": bool(clean),
        "faults": faults,
        "impulse_ns": _f(push.sum() * dt) if has_push else None,
        "mpc": mpc_stats(run),
    }
    if kind == "rist":
        in_time = settle_t is not None and settle_t <= c.rist_window_s + 1e-9
        out["checks"] = {"settled_in_window": in_time, "clean": clean}
        out["success"] = bool(in_time and clean)
    elif kind == "hvt":
        h_ref = np.broadcast_to(np.asarray(run.get("h_ref", 0.9), dtype=float), t.shape)
        steps = hvt_steps(t, err["h_m"] + h_ref, h_ref, err["torso_rad"], c)
        out["steps"] = steps
        out["success"] = bool(clean and all(s["ok"] for s in steps))
    else:
        if has_push:
            t_end = float(t[np.flatnonzero(push != 0)[-1]]) + dt
        else:
            t_end = 0.0
        rec_t = None if settle_t is None else max(0.0, settle_t - t_end)
        recovered = bool(clean and rec_t is not None and rec_t <= c.recover_window_s + 1e-9)
        out["recovered"] = recovered
        out["recovery_time_s"] = rec_t
        out["success"] = recovered
    return out
