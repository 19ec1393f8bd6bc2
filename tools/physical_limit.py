"""Physical push-recovery limit of the TPM (SPEC section 9, "physical limit").

The largest horizontal impulse J [N s] at the torso COM, applied at the nominal stance
from rest, from which some trajectory returns to the nominal stance at rest within
T = 3 s while respecting the torque limits, the three foot conditions, the joint limits
and keeping the knee, hip and head above the ground.

Transcription (see docs/physical_limit.md): the joint accelerations a_k at N + 1 nodes
are decision variables and are linear in time between nodes, so q and qd integrate
exactly (v_{k+1} = v_k + h (a_k + a_{k+1}) / 2, q_{k+1} = q_k + h v_k + h^2 (2 a_k +
a_{k+1}) / 6). Torques follow by inverse dynamics tau = D a + H and the ground reaction
f = m (Jc a + Jcdot qd + g z_hat); all constraints are imposed at every node and at the
interval midpoints (n_sub = 2), and re-checked numerically afterwards, also half-way
between the constrained points. J itself is a decision variable;
IPOPT maximises it after a continuation of feasibility solves over a ramp of fixed J.

Usage: python tools/physical_limit.py [--direction both|pos|neg] [--N 200] [--json OUT]
The last line printed is a JSON summary.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from tpm_casadi import (  # noqa: E402
    TpmModel, TpmParams, build_model, impulse_velocity, nominal_stance)


@dataclass(frozen=True)
class LimitConfig:
    """Problem and solver settings."""

    horizon_s: float = 3.0  # time to return to the nominal stance at rest [s]
    n_intervals: int = 200
    unilateral: bool = True  # f_z >= 0, friction cone, CoP in foot; False: pitfall variant
    terminal_nominal: bool = True  # False: pitfall variant, end at rest in any posture
    ground_margin_m: float = 0.0  # knee, hip and head heights >= this [m]
    n_sub: int = 2  # constrained points per interval: 1 nodes only, 2 + midpoints, 4 quarters
    reg_weight: float = 1e-6  # weight of the acceleration regulariser (makes the NLP regular)
    ramp: tuple[float, ...] = (0.5, 1.0)  # continuation, x ankle-strategy bound
    max_iter: int = 3000
    tol: float = 1e-8
    print_level: int = 0


@dataclass
class LimitResult:
    """Outcome of one limit solve (one push direction)."""

    direction: int  # +1 forward (+x) push, -1 backward
    impulse_ns: float  # the limit J [N s], positive in either direction
    converged: bool
    status: str
    iterations: int
    solve_time_s: float
    n_intervals: int
    t: np.ndarray = field(repr=False)  # (N+1,) node times [s]
    q: np.ndarray = field(repr=False)  # (N+1, 3) [rad]
    qd: np.ndarray = field(repr=False)  # (N+1, 3) [rad/s]
    qdd: np.ndarray = field(repr=False)  # (N+1, 3) [rad/s^2]
    continuation: list[tuple[float, bool]] = field(default_factory=list)  # (J, feasible)


def ankle_strategy_bound(p: TpmParams | None = None) -> float:
    """Analytic ankle-strategy bound J = m z omega d_max / h_push [N s] (SPEC section 9).

    h_push is the height of the torso COM at the nominal stance.
    """
    p = p or TpmParams()
    mdl = build_model(p)
    h_push = float(mdl.com_torso(nominal_stance(p))[1])
    omega = math.sqrt(p.g / p.h_nom)
    return p.m_total * p.h_nom * omega * p.d_max / h_push


def interp_state(q0, v0, a0, a1, h: float, s: float):
    """State at time s in [0, h] of an interval with linear acceleration a0 -> a1.

    Works element-wise on numpy arrays and column-wise on CasADi matrices."""
    da = (a1 - a0) / h
    a = a0 + s * da
    v = v0 + s * a0 + s * s / 2 * da
    q = q0 + s * v0 + s * s / 2 * a0 + s ** 3 / 6 * da
    return q, v, a


def path_constraints(mdl: TpmModel, q, qd, qdd, unilateral: bool = True):
    """Constraint values g <= 0 at one node (CasADi or numeric), with their labels.

    Torque limits, foot conditions and link heights (the margin is applied by the caller).
    """
    p = mdl.p
    tau = mdl.tau_id(q, qd, qdd)
    f = mdl.grf(q, qd, qdd)
    pts = mdl.points(q)
    fx, fz = f[0], f[1]
    g = [tau - p.tau_max, -tau - p.tau_max]
    labels = [f"tau{i}_max" for i in range(3)] + [f"tau{i}_min" for i in range(3)]
    if unilateral:
        g += [-fz, fx - p.mu * fz, -fx - p.mu * fz, tau[0] - p.d_max * fz,
              -tau[0] - p.d_max * fz]
        labels += ["fz_min", "fric_pos", "fric_neg", "cop_pos", "cop_neg"]
    else:  # the pitfall: only the static CoP bound, no unilateral force or friction
        cop = p.m_total * p.g * p.d_max
        g += [tau[0] - cop, -tau[0] - cop]
        labels += ["cop_static_pos", "cop_static_neg"]
    g += [-pts[1, 0], -pts[1, 1], -pts[1, 2]]  # heights of knee, hip, head
    labels += ["knee_z", "hip_z", "head_z"]
    return ca.vertcat(*g), labels


class LimitProblem:
    """The NLP for one push direction; built once, solved for a ramp of J then maximised."""

    def __init__(self, direction: int, cfg: LimitConfig, p: TpmParams | None = None):
        self.direction = 1 if direction >= 0 else -1
        self.cfg = cfg
        self.mdl = build_model(p)
        self.p = self.mdl.p
        self.q_nom = nominal_stance(self.p)
        N = cfg.n_intervals
        h = cfg.horizon_s / N
        self.h = h
        mdl = self.mdl

        J = ca.SX.sym("J")
        Q = ca.SX.sym("Q", 3, N + 1)
        V = ca.SX.sym("V", 3, N + 1)
        A = ca.SX.sym("A", 3, N + 1)
        w_max = ca.SX.sym("w_max")  # 1: maximise J; 0: feasibility at fixed J

        # Velocity jump per unit impulse at the nominal stance (D, Jt constant there).
        self.dv_per_ns = impulse_velocity(mdl, self.q_nom, float(self.direction))

        g, lbg, ubg = [], [], []

        def eq(expr):
            g.append(ca.vec(expr))
            n = g[-1].shape[0]
            lbg.extend([0.0] * n)
            ubg.extend([0.0] * n)

        # Dynamics: exact integration of the piecewise-linear acceleration.
        a0, a1 = A[:, :-1], A[:, 1:]
        eq(V[:, 1:] - V[:, :-1] - h / 2 * (a0 + a1))
        eq(Q[:, 1:] - Q[:, :-1] - h * V[:, :-1] - h * h / 6 * (2 * a0 + a1))
        # Initial state: nominal stance with the impulse's velocity jump.
        eq(Q[:, 0] - self.q_nom)
        eq(V[:, 0] - J * self.dv_per_ns)
        # Terminal state.
        if cfg.terminal_nominal:
            eq(Q[:, N] - self.q_nom)
            eq(V[:, N])
        else:  # pitfall variant: at rest (and staying at rest) in any posture
            eq(V[:, N])
            eq(A[:, N])

        qs, vs, as_ = ca.SX.sym("q", 3), ca.SX.sym("v", 3), ca.SX.sym("a", 3)
        gp, self.labels = path_constraints(mdl, qs, vs, as_, cfg.unilateral)
        gp_ub = np.zeros(gp.shape[0])
        gp_ub[-3:] = -cfg.ground_margin_m
        path_fun = ca.Function("path", [qs, vs, as_], [gp])
        self.path_fun = path_fun
        G = path_fun.map(N + 1)(Q, V, A)
        g.append(ca.vec(G))
        lbg.extend([-ca.inf] * G.numel())
        ubg.extend(np.tile(gp_ub, N + 1).tolist())
        for j in range(1, cfg.n_sub):
            # Same constraints inside the intervals, on the exact trajectory: with node-only
            # constraints IPOPT chatters between nodes (measured: N = 60 gave 7 kN friction
            # violations half-way between nodes and a meaningless "limit" of 77 / 98 N s).
            Qm, Vm, Am = interp_state(Q[:, :-1], V[:, :-1], A[:, :-1], A[:, 1:], h,
                                      h * j / cfg.n_sub)
            Gm = path_fun.map(N)(Qm, Vm, Am)
            g.append(ca.vec(Gm))
            lbg.extend([-ca.inf] * Gm.numel())
            ubg.extend(np.tile(gp_ub, N).tolist())

        # Objective: -J plus a small regulariser on the accelerations (trapezoidal
        # integral, scaled so that it is O(1) for accelerations of O(10 rad/s^2)).
        reg = ca.sumsqr(A) * h / (cfg.horizon_s * 100.0)
        obj = -w_max * J + cfg.reg_weight * reg

        x = ca.vertcat(J, ca.vec(Q), ca.vec(V), ca.vec(A))
        self.nx = x.shape[0]
        nlp = {"x": x, "f": obj, "g": ca.vertcat(*g), "p": w_max}
        opts = {
            "ipopt.print_level": cfg.print_level,
            "ipopt.max_iter": cfg.max_iter,
            "ipopt.tol": cfg.tol,
            "ipopt.acceptable_tol": 1e-6,
            "ipopt.mu_strategy": "adaptive",
            "ipopt.linear_solver": "mumps",
            "print_time": False,
        }
        self.solver = ca.nlpsol("limit", "ipopt", nlp, opts)
        self.lbg = np.array(lbg)
        self.ubg = np.array(ubg)

        lbx = np.full(self.nx, -np.inf)
        ubx = np.full(self.nx, np.inf)
        lbx[0], ubx[0] = 0.0, 500.0
        qlo = np.tile(self.p.q_min, N + 1)
        qhi = np.tile(self.p.q_max, N + 1)
        iq = slice(1, 1 + 3 * (N + 1))
        lbx[iq], ubx[iq] = qlo, qhi
        self.lbx, self.ubx = lbx, ubx

    def _pack(self, J: float, Q: np.ndarray, V: np.ndarray, A: np.ndarray) -> np.ndarray:
        # CasADi vec() is column-major: node by node, 3 joints each.
        return np.concatenate([[J], Q.ravel(), V.ravel(), A.ravel()])

    def _unpack(self, x: np.ndarray):
        N1 = self.cfg.n_intervals + 1
        J = float(x[0])
        Q = x[1:1 + 3 * N1].reshape(N1, 3)
        V = x[1 + 3 * N1:1 + 6 * N1].reshape(N1, 3)
        A = x[1 + 6 * N1:].reshape(N1, 3)
        return J, Q, V, A

    def initial_guess(self) -> np.ndarray:
        N1 = self.cfg.n_intervals + 1
        return self._pack(0.0, np.tile(self.q_nom, (N1, 1)), np.zeros((N1, 3)),
                          np.zeros((N1, 3)))

    def solve(self, x0: np.ndarray, fixed_J: float | None = None):
        """One IPOPT solve: fixed J (feasibility) or J free (maximise)."""
        lbx, ubx = self.lbx.copy(), self.ubx.copy()
        if fixed_J is not None:
            lbx[0] = ubx[0] = fixed_J
            x0 = x0.copy()
            x0[0] = fixed_J
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg,
                          p=0.0 if fixed_J is not None else 1.0)
        dt = time.perf_counter() - t0
        st = self.solver.stats()
        return np.array(sol["x"]).ravel(), st["return_status"], st["iter_count"], dt

    def run(self) -> LimitResult:
        """Continuation over a ramp of fixed J, then maximise J from the last feasible."""
        cfg = self.cfg
        J_ank = ankle_strategy_bound(self.p)
        x = self.initial_guess()
        x_ok = x
        cont: list[tuple[float, bool]] = []
        total = 0.0
        iters = 0
        for r in cfg.ramp:
            Jr = r * J_ank
            xs, status, it, dt = self.solve(x_ok, fixed_J=Jr)
            total += dt
            iters += it
            ok = status == "Solve_Succeeded"
            cont.append((Jr, ok))
            if not ok:
                break
            x_ok = xs
        xs, status, it, dt = self.solve(x_ok)
        total += dt
        iters += it
        converged = status == "Solve_Succeeded"
        J, Q, V, A = self._unpack(xs)
        N = cfg.n_intervals
        return LimitResult(
            direction=self.direction, impulse_ns=J, converged=converged, status=status,
            iterations=iters, solve_time_s=total, n_intervals=N,
            t=np.linspace(0.0, cfg.horizon_s, N + 1), q=Q, qd=V, qdd=A, continuation=cont)


@dataclass
class CheckReport:
    """Numerical re-check of a trajectory (independent numpy evaluation of the model)."""

    max_violation_nodes: float  # largest constraint violation at the nodes (SI units)
    max_violation_sub: float  # same at the constrained points inside the intervals
    worst_label_sub: str
    max_violation_between: float  # same half-way between constrained points (unconstrained)
    worst_label_between: str
    max_defect: float  # largest dynamics-defect residual
    initial_error: float  # |q0 - q_nom| + |qd0 - J dv|
    terminal_error: float  # |qN - q_nom| + |qdN|
    joint_limit_violation: float
    tau_peak: np.ndarray  # (3,) [N m]
    fz_min: float  # [N]
    min_height: float  # lowest of knee, hip, head [m]


def check_trajectory(res: LimitResult, cfg: LimitConfig, p: TpmParams | None = None,
                     ) -> CheckReport:
    """Re-evaluate all constraints numerically at the nodes, at the constrained points
    inside the intervals and half-way between constrained points."""
    mdl = build_model(p)
    p = mdl.p
    qn = nominal_stance(p)
    h = cfg.horizon_s / res.n_intervals
    Q, V, A = res.q, res.qd, res.qdd

    def viol(q, v, a):
        gv, labels = path_constraints(mdl, q, v, a, cfg.unilateral)
        gv = np.array(gv).ravel()
        gv[-3:] += cfg.ground_margin_m
        k = int(np.argmax(gv))
        return max(0.0, float(gv[k])), labels[k], gv

    vn = [viol(Q[k], V[k], A[k]) for k in range(len(Q))]
    # Midpoints of the exact piecewise-linear-acceleration trajectory.
    ns = cfg.n_sub
    sub = [viol(*interp_state(Q[k], V[k], A[k], A[k + 1], h, h * j / ns))
           for k in range(res.n_intervals) for j in range(1, ns)] or [(0.0, "-", None)]
    # Points half-way between constrained ones show what happens where nothing is imposed.
    betw = [viol(*interp_state(Q[k], V[k], A[k], A[k + 1], h, h * (j + 0.5) / ns))
            for k in range(res.n_intervals) for j in range(ns)]
    defect_v = V[1:] - V[:-1] - h / 2 * (A[:-1] + A[1:])
    defect_q = Q[1:] - Q[:-1] - h * V[:-1] - h * h / 6 * (2 * A[:-1] + A[1:])
    dv = impulse_velocity(mdl, qn, float(res.direction)) * res.impulse_ns
    init_err = float(np.abs(Q[0] - qn).max() + np.abs(V[0] - dv).max())
    if cfg.terminal_nominal:
        term_err = float(np.abs(Q[-1] - qn).max() + np.abs(V[-1]).max())
    else:
        term_err = float(np.abs(V[-1]).max())
    jl = float(max(0.0, (np.array(p.q_min) - Q).max(), (Q - np.array(p.q_max)).max()))
    taus = np.array([np.array(mdl.tau_id(Q[k], V[k], A[k])).ravel() for k in range(len(Q))])
    fz = np.array([float(mdl.grf(Q[k], V[k], A[k])[1]) for k in range(len(Q))])
    heights = np.array([np.array(mdl.points(Q[k]))[1] for k in range(len(Q))])
    k_sub = int(np.argmax([m[0] for m in sub]))
    k_bet = int(np.argmax([m[0] for m in betw]))
    return CheckReport(
        max_violation_nodes=max(v[0] for v in vn),
        max_violation_sub=sub[k_sub][0], worst_label_sub=sub[k_sub][1],
        max_violation_between=betw[k_bet][0], worst_label_between=betw[k_bet][1],
        max_defect=float(max(np.abs(defect_v).max(), np.abs(defect_q).max())),
        initial_error=init_err, terminal_error=term_err, joint_limit_violation=jl,
        tau_peak=np.abs(taus).max(axis=0), fz_min=float(fz.min()),
        min_height=float(heights.min()))


def solve_limit(direction: int, cfg: LimitConfig, p: TpmParams | None = None,
                ) -> tuple[LimitResult, CheckReport]:
    """Build, solve and re-check the limit for one push direction (+1 or -1)."""
    prob = LimitProblem(direction, cfg, p)
    res = prob.run()
    return res, check_trajectory(res, cfg, p)


def _row(name: str, res: LimitResult, chk: CheckReport) -> str:
    tp = "/".join(f"{t:.0f}" for t in chk.tau_peak)
    return (f"{name:<34} {res.impulse_ns:9.3f} {str(res.converged):>5} {res.iterations:6d} "
            f"{res.solve_time_s:8.2f} {chk.max_violation_nodes:9.1e} "
            f"{chk.max_violation_sub:9.1e} {chk.max_violation_between:9.1e} {tp:>13} "
            f"{chk.fz_min:7.1f} {chk.min_height:6.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--direction", choices=["both", "pos", "neg"], default="both")
    ap.add_argument("--N", type=int, default=200, help="collocation intervals over 3 s")
    ap.add_argument("--json", type=Path, default=None, help="write the summary JSON here")
    ap.add_argument("--pitfalls", action="store_true",
                    help="also solve the two meaningless pitfall variants of SPEC section 9")
    ap.add_argument("--n-sub", type=int, default=2,
                    help="constrained points per interval (1 nodes only: chatters, meaningless)")
    ap.add_argument("--traj", type=Path, default=None,
                    help="save the optimal trajectories here (.npz: t, q_pos, qd_pos, ...)")
    ap.add_argument("--verbose", action="store_true", help="IPOPT output")
    args = ap.parse_args(argv)

    cfg = LimitConfig(n_intervals=args.N, n_sub=args.n_sub,
                      print_level=5 if args.verbose else 0)
    p = TpmParams()
    J_ank = ankle_strategy_bound(p)
    dirs = {"both": [1, -1], "pos": [1], "neg": [-1]}[args.direction]
    print(f"TPM physical push limit: horizon {cfg.horizon_s} s, N = {cfg.n_intervals} "
          f"intervals, {cfg.n_sub} constrained points each, "
          f"q_nom = {np.round(nominal_stance(p), 5).tolist()} rad")
    print(f"ankle-strategy bound J = m z omega d_max / h_push = {J_ank:.3f} N s")
    hdr = (f"{'case':<34} {'J [N s]':>9} {'conv':>5} {'iters':>6} {'time[s]':>8} "
           f"{'viol_node':>9} {'viol_sub':>9} {'viol_betw':>9} {'|tau|pk N m':>13} "
           f"{'fz_min':>7} {'z_min':>6}")
    print(hdr)
    print("-" * len(hdr))
    summary: dict = {"limit_pos_ns": None, "limit_neg_ns": None,
                     "ankle_strategy_bound_ns": J_ank, "converged": True,
                     "N": cfg.n_intervals, "horizon_s": cfg.horizon_s}
    details: dict = {}
    trajs: dict = {}
    for d in dirs:
        res, chk = solve_limit(d, cfg, p)
        key = "pos" if d > 0 else "neg"
        print(_row(f"{'+x' if d > 0 else '-x'} push (physical limit)", res, chk))
        summary[f"limit_{key}_ns"] = res.impulse_ns
        trajs.update({"t": res.t, f"q_{key}": res.q, f"qd_{key}": res.qd,
                      f"qdd_{key}": res.qdd, f"J_{key}": res.impulse_ns})
        summary["converged"] = bool(summary["converged"] and res.converged)
        details[key] = {"status": res.status, "iterations": res.iterations,
                        "solve_time_s": res.solve_time_s,
                        "max_violation_nodes": chk.max_violation_nodes,
                        "max_violation_sub": chk.max_violation_sub,
                        "max_violation_between": chk.max_violation_between,
                        "worst_between": chk.worst_label_between,
                        "continuation": res.continuation}
    summary["details"] = details
    if args.pitfalls:
        print("pitfall variants (physically MEANINGLESS, shown only to document SPEC §9):")
        pit: dict = {}
        variants = [("no unilateral/friction", {"unilateral": False}, "no_unilateral"),
                    ("ends crouched (any rest posture)", {"terminal_nominal": False},
                     "no_terminal_stance")]
        for name, kw, key in variants:
            c2 = LimitConfig(n_intervals=cfg.n_intervals, n_sub=cfg.n_sub,
                             print_level=cfg.print_level, **kw)
            for d in dirs:
                res, chk = solve_limit(d, c2, p)
                print(_row(f"  {'+x' if d > 0 else '-x'} {name}", res, chk))
                pit[f"{key}_{'pos' if d > 0 else 'neg'}_ns"] = res.impulse_ns
                pit[f"{key}_{'pos' if d > 0 else 'neg'}_converged"] = res.converged
        summary["pitfalls_meaningless"] = pit
    if args.traj is not None:
        args.traj.parent.mkdir(parents=True, exist_ok=True)
        np.savez(args.traj, **trajs)
    summary["n_sub"] = cfg.n_sub
    line = json.dumps(summary)
    if args.json is not None:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(line + "\n")
    print(line)
    return 0 if summary["converged"] else 1


if __name__ == "__main__":
    sys.exit(main())
