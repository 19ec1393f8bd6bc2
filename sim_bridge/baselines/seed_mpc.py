"""Faithful Python reimplementation of the seed thesis' MPC solver: the runtime baseline.

Seed chapter 3: single shooting with the modified Euler method (algorithm 5), gradient and
Hessian by 2-point central differences of the cost, nonlinear Newton's optimisation (NNO,
algorithm 2, full Hessian-step, no line search) and nonlinear gradient descent (NGD,
algorithm 4) with backtracking line search (algorithm 3). Pure Python loops, as the seed:
the finite-difference Hessian (about 2N^2 cost calls, N = 2P) is its documented bottleneck
and is kept on purpose. The cost itself is `mpc_problem.cost`, the shared definition.

Break codes (seed §5.1): -2 divergence (NaN/Inf), -1 iteration cap, 0 zero cost,
1 FOOC ||grad f||_2 < eps, 2 zero change (step norm below threshold).

Reading of the seed's pseudocode where it is garbled or silent (documented choices):
- Algorithm 3 loops "while y <= eps", which would never backtrack a growing cost; it is
  read as "shrink alpha by gamma until the cost decreases" (an inf/NaN trial never does).
- The zero-change break (code 2) is not in algorithms 2 and 4 but is among the codes of
  §5.1; it is tested after each step, on the step's 2-norm.
- A singular finite-difference Hessian (np.linalg.solve fails) is reported as -2.
- Algorithm 2 takes the full Hessian-step. From the LQR feedback-rollout cold start that
  step leaves a barrier's domain (code -2) for most states (12 of 20 at P = 10 and 20);
  the seed, warm-started in its closed loop, saw 3.95 %. `nno_line_search=True` applies
  the seed's own algorithm 3 to the Hessian-step (first trial 1, halved until the cost
  does not increase); that variant is the converging baseline the benchmark times.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, replace

import numpy as np

from sim_bridge.baselines import mpc_problem as mp

CODE_DIVERGED = -2
CODE_ITER_CAP = -1
CODE_ZERO_COST = 0
CODE_FOOC = 1
CODE_ZERO_CHANGE = 2


@dataclass(frozen=True)
class SeedSettings:
    """Solver settings of the seed baseline."""

    eps_cost: float = 1e-6  # zero-cost break: f < eps_cost (seed: one eps for both)
    eps_grad: float = 1e-6  # FOOC break: ||grad||_2 < eps_grad
    eps_step: float = 1e-12  # zero-change break: ||step||_2 < eps_step
    max_iter: int = 100  # iteration cap (seed: 5..10 warm-started)
    h_grad: float = 1e-5  # central-difference step for the gradient
    h_hess: float = 1e-4  # central-difference step for the Hessian
    alpha0: float = 2.0  # NGD: initial alpha of the line search (first trial gamma*alpha0)
    gamma: float = 0.5  # NGD: backtracking factor
    max_ls: int = 60  # line-search iteration cap
    nno_line_search: bool = False  # NNO: backtrack the Hessian-step (not in algorithm 2)


@dataclass
class SeedResult:
    """Outcome of one solve."""

    V: np.ndarray  # (2P,) final inputs [L_c, u_a] per window
    code: int  # break code, see module docstring
    iterations: int  # outer iterations (Hessian- or alpha-steps taken)
    grad_norm: float  # ||grad f||_2 at V (central differences; nan if f(V) is not finite)
    cost: float  # f(V)
    cost_calls: int = 0  # number of cost evaluations
    wall_s: float = 0.0  # wall-clock time of the solve (s)
    history: list[float] = field(default_factory=list)  # cost after each iteration


def seed_params(**kw: object) -> mp.MPCParams:
    """MPC parameters with the seed's modified Euler discretisation (other fields: docs)."""
    return mp.MPCParams(discretisation="euler", **kw)  # type: ignore[arg-type]


def modified_euler_step(
    A: np.ndarray, B: np.ndarray, s: np.ndarray, v: np.ndarray, h: float
) -> np.ndarray:
    """One window of seed algorithm 5 for s' = A s + B v with v held (for reference).

    Equal to A_d s + B_d v with the "euler" (A_d, B_d) of mpc_problem.discretise.
    """
    ds0 = A @ s + B @ v
    s_eu = s + h * ds0
    dsf = A @ s_eu + B @ v
    return s + 0.5 * h * (ds0 + dsf)


class _Counted:
    """The cost as a function of V alone, counting calls."""

    def __init__(self, p: mp.MPCParams, s0: np.ndarray, v_prev: np.ndarray) -> None:
        self.p, self.s0, self.v_prev, self.calls = p, s0, v_prev, 0

    def __call__(self, x: np.ndarray) -> float:
        self.calls += 1
        return mp.cost(self.p, x, self.s0, self.v_prev)


def fd_gradient(f: _Counted, x: np.ndarray, h: float) -> np.ndarray:
    """2-point central-difference gradient: 2N cost calls."""
    n = x.size
    g = np.empty(n)
    for i in range(n):
        xp = x.copy()
        xp[i] += h
        xm = x.copy()
        xm[i] -= h
        g[i] = (f(xp) - f(xm)) / (2.0 * h)
    return g


def fd_hessian(f: _Counted, x: np.ndarray, fx: float, h: float) -> np.ndarray:
    """Central-difference Hessian from cost calls, symmetric fill: 2N + 2N(N-1) calls."""
    n = x.size
    H = np.empty((n, n))
    inv_h2 = 1.0 / (h * h)
    for i in range(n):
        xp = x.copy()
        xp[i] += h
        xm = x.copy()
        xm[i] -= h
        H[i, i] = (f(xp) - 2.0 * fx + f(xm)) * inv_h2
        for j in range(i + 1, n):
            xpp = x.copy()
            xpp[i] += h
            xpp[j] += h
            xpm = x.copy()
            xpm[i] += h
            xpm[j] -= h
            xmp = x.copy()
            xmp[i] -= h
            xmp[j] += h
            xmm = x.copy()
            xmm[i] -= h
            xmm[j] -= h
            hij = (f(xpp) - f(xpm) - f(xmp) + f(xmm)) * (0.25 * inv_h2)
            H[i, j] = hij
            H[j, i] = hij
    return H


def _finite(a: float | np.ndarray) -> bool:
    return bool(np.all(np.isfinite(a)))


def _finish(
    f: _Counted,
    x: np.ndarray,
    code: int,
    it: int,
    gn: float,
    y: float,
    t0: float,
    hist: list[float],
    settings: SeedSettings,
) -> SeedResult:
    """Stop the clock, then (untimed, uncounted) fill in the gradient norm at the final V."""
    wall = time.perf_counter() - t0
    calls = f.calls
    if math.isnan(gn) and _finite(y):
        gn = float(np.linalg.norm(fd_gradient(f, x, settings.h_grad)))
    return SeedResult(x, code, it, gn, y, calls, wall, hist)


def nno(
    p: mp.MPCParams,
    s0: np.ndarray,
    v_prev: np.ndarray,
    V0: np.ndarray,
    settings: SeedSettings = SeedSettings(),
) -> SeedResult:
    """Seed algorithm 2: Newton's optimisation, full Hessian-step (or backtracked, see docs)."""
    t0 = time.perf_counter()
    f = _Counted(p, np.asarray(s0, dtype=float), np.asarray(v_prev, dtype=float))
    x = np.asarray(V0, dtype=float).reshape(-1).copy()
    y = f(x)
    it, gn, code = 0, math.nan, CODE_ITER_CAP
    hist: list[float] = []
    if not _finite(y):
        code = CODE_DIVERGED
    while code != CODE_DIVERGED:
        if y < settings.eps_cost:  # break code 0
            code = CODE_ZERO_COST
            break
        g = fd_gradient(f, x, settings.h_grad)
        if not _finite(g):
            code = CODE_DIVERGED
            break
        gn = float(np.linalg.norm(g))
        if gn < settings.eps_grad:  # break code 1
            code = CODE_FOOC
            break
        H = fd_hessian(f, x, y, settings.h_hess)
        if not _finite(H):
            code = CODE_DIVERGED
            break
        try:
            step = np.linalg.solve(H, g)
        except np.linalg.LinAlgError:
            code = CODE_DIVERGED
            break
        if settings.nno_line_search:
            # Seed algorithm 3 on the Hessian-step: first trial t = 1, halved until the
            # cost does not increase (an inf/NaN trial never passes).
            y_old = y
            x, y, t = backtracking_line_search(
                f, x, y, step, replace(settings, alpha0=1.0 / settings.gamma)
            )
            step = t * step
            if not y <= y_old:
                y = math.nan  # line search exhausted: report as divergence
        else:
            x = x - step  # Hessian-step
            y = f(x)
        it += 1
        hist.append(y)
        if not _finite(y):  # break code -2
            code = CODE_DIVERGED
            break
        gn = math.nan  # the gradient at the new x is not known yet
        if float(np.linalg.norm(step)) < settings.eps_step:  # break code 2
            code = CODE_ZERO_CHANGE
            break
        if it >= settings.max_iter:  # break code -1
            code = CODE_ITER_CAP
            break
    return _finish(f, x, code, it, gn, y, t0, hist, settings)


def backtracking_line_search(
    f: _Counted, x: np.ndarray, y0: float, g: np.ndarray, settings: SeedSettings
) -> tuple[np.ndarray, float, float]:
    """Seed algorithm 3 (read as: shrink alpha until the cost decreases)."""
    alpha = settings.alpha0
    x_new, y_new = x, math.inf
    for _ in range(settings.max_ls):
        alpha *= settings.gamma
        x_new = x - alpha * g
        y_new = f(x_new)
        if y_new <= y0:  # False for inf and NaN
            break
    return x_new, y_new, alpha


def ngd(
    p: mp.MPCParams,
    s0: np.ndarray,
    v_prev: np.ndarray,
    V0: np.ndarray,
    settings: SeedSettings = SeedSettings(),
) -> SeedResult:
    """Seed algorithm 4: gradient descent, alpha from backtracking line search."""
    t0 = time.perf_counter()
    f = _Counted(p, np.asarray(s0, dtype=float), np.asarray(v_prev, dtype=float))
    x = np.asarray(V0, dtype=float).reshape(-1).copy()
    y = f(x)
    it, gn, code = 0, math.nan, CODE_ITER_CAP
    hist: list[float] = []
    if not _finite(y):
        code = CODE_DIVERGED
    while code != CODE_DIVERGED:
        if y < settings.eps_cost:
            code = CODE_ZERO_COST
            break
        g = fd_gradient(f, x, settings.h_grad)
        if not _finite(g):
            code = CODE_DIVERGED
            break
        gn = float(np.linalg.norm(g))
        if gn < settings.eps_grad:
            code = CODE_FOOC
            break
        x_new, y_new, alpha = backtracking_line_search(f, x, y, g, settings)
        it += 1
        if not _finite(y_new):  # line search exhausted without a finite cost
            x, y, code = x_new, y_new, CODE_DIVERGED
            break
        step_norm = alpha * gn
        x, y = x_new, y_new  # alpha-step
        hist.append(y)
        gn = math.nan
        if step_norm < settings.eps_step:
            code = CODE_ZERO_CHANGE
            break
        if it >= settings.max_iter:
            code = CODE_ITER_CAP
            break
    return _finish(f, x, code, it, gn, y, t0, hist, settings)


def solve(
    p: mp.MPCParams,
    s0: np.ndarray,
    v_prev: np.ndarray,
    V0: np.ndarray | None = None,
    method: str = "nno",
    settings: SeedSettings = SeedSettings(),
) -> SeedResult:
    """Solve from V0 (default: the LQR feedback-rollout guess) with "nno" or "ngd"."""
    if V0 is None:
        V0 = mp.lqr_rollout_guess(p, np.asarray(s0, dtype=float))
    if method == "nno":
        return nno(p, s0, v_prev, V0, settings)
    if method == "ngd":
        return ngd(p, s0, v_prev, V0, settings)
    raise ValueError(f"method must be 'nno' or 'ngd', got {method!r}")


__all__ = [
    "CODE_DIVERGED", "CODE_ITER_CAP", "CODE_ZERO_COST", "CODE_FOOC", "CODE_ZERO_CHANGE",
    "SeedSettings", "SeedResult", "seed_params", "modified_euler_step", "fd_gradient",
    "fd_hessian", "nno", "ngd", "solve", "backtracking_line_search",
]
