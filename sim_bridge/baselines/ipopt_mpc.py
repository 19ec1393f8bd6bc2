"""CasADi + IPOPT on the identical MPC cost (the general-purpose NLP peer of SPEC §10).

The cost expression is the one of docs/mpc_cost.md (mpc_problem.cost) with the states
substituted (single shooting), built once per (P, parameters, settings) with s0 and v_prev
as NLP parameters; `IpoptMPC.solve` then reuses the built solver, so the timing is that of
a solve, not of a build. The problem is passed unconstrained: the log barriers are the
constraints, and IPOPT cuts a trial step back when the cost evaluates to NaN outside their
domain. With `bounds=True` the input bounds +-vmax are also given as variable bounds (with
bound_relax_factor = 0); that keeps IPOPT's iterates inside them and, the optimum being
strictly interior, does not move it beyond IPOPT's final barrier parameter.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from sim_bridge.baselines import mpc_problem as mp


@dataclass(frozen=True)
class IpoptSettings:
    """IPOPT options used for the peer."""

    tol: float = 1e-10  # IPOPT overall NLP error tolerance
    max_iter: int = 200
    bounds: bool = False  # also pass |v| < vmax as variable bounds
    linear_solver: str = "mumps"


@dataclass
class IpoptStats:
    """Outcome of one IPOPT solve."""

    success: bool
    return_status: str
    iterations: int
    wall_s: float  # wall-clock time of the solver call (s), measured here
    eval_wall_s: float  # of which in CasADi function evaluations (f, grad f, Hessian) (s)
    grad_norm: float  # ||grad f||_2 at V (analytic, mpc_problem.gradient)


def cost_expression(p: mp.MPCParams, V, s0, v_prev):  # noqa: ANN001, ANN201 (casadi types)
    """The cost of docs/mpc_cost.md as a CasADi expression in V (2P), s0 (2), v_prev (2)."""
    import casadi as ca

    A_d, B_d = p.AB_d
    Ad, Bd = ca.DM(A_d), ca.DM(B_d)
    Ws, Wd = p.W_s, p.W_delta
    c = p.c
    vm2 = (p.vmax**2).tolist()
    z2 = p.zeta**2
    s = s0
    v_last = v_prev
    J = 0
    for k in range(p.P):
        v = V[2 * k:2 * k + 2]
        for i in range(2):
            J += p.w_v2 * (np.log(vm2[i]) - ca.log(vm2[i] - v[i] ** 2))
        dv = v - v_last
        J += Wd[0] * dv[0] ** 2 + Wd[1] * dv[1] ** 2
        v_last = v
        s = ca.mtimes(Ad, s) + ca.mtimes(Bd, v)
        e0, e1 = s[0] - p.s_ref[0], s[1] - p.s_ref[1]
        J += Ws[0] * e0**2 + Ws[1] * e1**2
        y = c[0] * s[0] + c[1] * s[1]
        J += p.w_cp * (np.log(z2) - ca.log(z2 - y**2))
    return J


class IpoptMPC:
    """Prebuilt IPOPT solver for one (parameters, settings); solve many times."""

    def __init__(self, p: mp.MPCParams, settings: IpoptSettings = IpoptSettings()) -> None:
        import casadi as ca

        self.p, self.settings = p, settings
        V = ca.SX.sym("V", 2 * p.P)
        par = ca.SX.sym("par", 4)  # [s0 (2), v_prev (2)]
        f = cost_expression(p, V, par[0:2], par[2:4])
        opts = {
            "print_time": False,
            "show_eval_warnings": False,  # NaN trial points outside a barrier are expected
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.tol": settings.tol,
            "ipopt.max_iter": settings.max_iter,
            "ipopt.linear_solver": settings.linear_solver,
        }
        if settings.bounds:
            opts["ipopt.bound_relax_factor"] = 0.0
        self._solver = ca.nlpsol("mpc_ipopt", "ipopt", {"x": V, "p": par, "f": f}, opts)
        vmax = np.tile(p.vmax, p.P)
        self._lbx = -vmax if settings.bounds else -np.inf * np.ones(2 * p.P)
        self._ubx = vmax if settings.bounds else np.inf * np.ones(2 * p.P)

    def solve(
        self, s0: np.ndarray, v_prev: np.ndarray, V0: np.ndarray | None = None
    ) -> tuple[np.ndarray, float, IpoptStats]:
        """Minimise f(.; s0, v_prev) from V0 (default: the LQR feedback-rollout guess)."""
        s0 = np.asarray(s0, dtype=float)
        v_prev = np.asarray(v_prev, dtype=float)
        if V0 is None:
            V0 = mp.lqr_rollout_guess(self.p, s0)
        par = np.concatenate([s0, v_prev])
        t0 = time.perf_counter()
        sol = self._solver(x0=V0, p=par, lbx=self._lbx, ubx=self._ubx)
        wall = time.perf_counter() - t0
        st = self._solver.stats()
        V = np.asarray(sol["x"]).reshape(-1)
        f = mp.cost(self.p, V, s0, v_prev)
        gn = (
            float(np.linalg.norm(mp.gradient(self.p, V, s0, v_prev)))
            if np.isfinite(f)
            else float("nan")
        )
        stats = IpoptStats(
            success=bool(st.get("success", False)),
            return_status=str(st.get("return_status", "")),
            iterations=int(st.get("iter_count", -1)),
            wall_s=wall,
            eval_wall_s=float(sum(v for k, v in st.items() if k.startswith("t_wall_nlp_"))),
            grad_norm=gn,
        )
        return V, f, stats


def time_solves(
    solver: IpoptMPC, states: list[np.ndarray], v_prev: np.ndarray | None = None
) -> np.ndarray:
    """Wall-clock seconds per solve over `states` (LQR-rollout start each time)."""
    vp = np.zeros(2) if v_prev is None else v_prev
    return np.array([solver.solve(s, vp)[2].wall_s for s in states])
