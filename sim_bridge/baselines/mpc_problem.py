"""Numpy reference of the MPC problem of docs/mpc_cost.md (SPEC §3, §4).

Everything that minimises "the MPC cost" minimises `cost()` below. Decision vector
V = [v_0[L_c], v_0[u_a], v_1[L_c], ...] (2P numbers); state s = [x_c (m), L (kg m^2/s)],
input v = [L_c (kg m^2/s), u_a (N m)].

The cost is written as one plain loop over the horizon (scalar float arithmetic): it is the
reference, and it is also what the seed baseline calls thousands of times per solve. The
gradient and Hessian are exact and analytic (adjoint recursion / condensed prediction
matrices); they are the reference for the firmware's derivatives.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
import scipy.linalg

CAPTURE_FORMS = ("dcm", "seed")
DISCRETISATIONS = ("zoh", "euler")


@dataclass(frozen=True)
class MPCParams:
    """Parameters of the MPC problem; defaults are those of docs/mpc_cost.md."""

    m: float = 40.0  # total mass (kg)
    g: float = 9.81  # gravity (m/s^2)
    d_max: float = 0.1  # half foot length (m)
    z: float = 0.9  # COM height = h_ref (m)
    dt: float = 0.05  # window length (s)
    P: int = 20  # horizon (windows)
    W_s: tuple[float, float] = (2500.0, 1.0)  # diag of the state weight (seed: 2500, 10)
    W_delta: tuple[float, float] = (100.0, 0.0)  # diag of the input-change weight
    lc_max: float = 0.4  # L_c bound (kg m^2/s); <= 0 means zeta (the seed preset)
    w_v2: float = 1.0  # input log-barrier gain
    w_cp: float = 100.0  # capture log-barrier gain
    s_ref: tuple[float, float] = (0.0, 0.0)  # state reference [m, kg m^2/s]
    capture: str = "dcm"  # "dcm": c = [m z w, 1]; "seed": c = [0, 1]
    discretisation: str = "zoh"  # "zoh" exact; "euler": the seed's modified Euler
    lqr_R: tuple[float, float] = field(default=(1.0, 1e-3))  # diag R of the LQR start

    def __post_init__(self) -> None:
        if self.capture not in CAPTURE_FORMS:
            raise ValueError(f"capture must be one of {CAPTURE_FORMS}, got {self.capture!r}")
        if self.discretisation not in DISCRETISATIONS:
            raise ValueError(
                f"discretisation must be one of {DISCRETISATIONS}, got {self.discretisation!r}"
            )
        if int(self.P) != self.P or self.P < 1:
            raise ValueError(f"P must be a positive integer, got {self.P!r}")

    # ---- derived quantities (cached; the dataclass is frozen) ----
    @cached_property
    def omega(self) -> float:
        """ALIP natural frequency sqrt(g/z) (1/s)."""
        return math.sqrt(self.g / self.z)

    @cached_property
    def zeta(self) -> float:
        """Capture limit m z w d_max (kg m^2/s): the DCM/L at the foot edge."""
        return self.m * self.z * self.omega * self.d_max

    @cached_property
    def vmax(self) -> np.ndarray:
        """Input bounds [vmax_Lc (kg m^2/s), vmax_ua = m g d_max (N m)]; vmax_Lc = lc_max,
        or zeta when lc_max <= 0 (docs/mpc_cost.md)."""
        lc = self.lc_max if self.lc_max > 0 else self.zeta
        return np.array([lc, self.m * self.g * self.d_max])

    @cached_property
    def c(self) -> np.ndarray:
        """Capture-barrier output vector, y = c^T s (kg m^2/s)."""
        if self.capture == "dcm":
            return np.array([self.m * self.z * self.omega, 1.0])
        return np.array([0.0, 1.0])

    @cached_property
    def A(self) -> np.ndarray:
        """Continuous ALIP state matrix (2x2)."""
        return np.array([[0.0, 1.0 / (self.m * self.z)], [self.m * self.g, 0.0]])

    @cached_property
    def B(self) -> np.ndarray:
        """Continuous ALIP input matrix (2x2)."""
        return np.array([[-1.0 / (self.m * self.z), 0.0], [0.0, 1.0]])

    @cached_property
    def AB_d(self) -> tuple[np.ndarray, np.ndarray]:
        return discretise(self)

    @property
    def A_d(self) -> np.ndarray:
        return self.AB_d[0]

    @property
    def B_d(self) -> np.ndarray:
        return self.AB_d[1]

    @cached_property
    def lqr_K(self) -> np.ndarray:
        return lqr_gain(self)


def discretise(p: MPCParams) -> tuple[np.ndarray, np.ndarray]:
    """(A_d, B_d) for p.dt: closed-form exact ZOH, or the seed's modified Euler method."""
    A, B, dt = p.A, p.B, p.dt
    if p.discretisation == "euler":
        # Modified Euler (seed algorithm 5) with the input held over the window.
        A_d = np.eye(2) + dt * A + 0.5 * dt * dt * (A @ A)
        B_d = (dt * np.eye(2) + 0.5 * dt * dt * A) @ B
        return A_d, B_d
    w, mz = p.omega, p.m * p.z
    ch, sh = math.cosh(w * dt), math.sinh(w * dt)
    # A^2 = w^2 I, so expm(A t) = cosh(wt) I + sinh(wt)/w A.
    A_d = np.array([[ch, sh / (mz * w)], [mz * w * sh, ch]])
    # int_0^dt expm(A tau) dtau = sinh(w dt)/w I + (cosh(w dt) - 1)/w^2 A.
    B_d = (sh / w * np.eye(2) + (ch - 1.0) / (w * w) * A) @ B
    return A_d, B_d


def lqr_gain(p: MPCParams) -> np.ndarray:
    """Discrete LQR gain K (2x2) for (A_d, B_d, W_s, diag(lqr_R)); the feedback is v = -K s."""
    A_d, B_d = p.AB_d
    Q = np.diag(p.W_s)
    R = np.diag(p.lqr_R)
    X = scipy.linalg.solve_discrete_are(A_d, B_d, Q, R)
    return np.linalg.solve(R + B_d.T @ X @ B_d, B_d.T @ X @ A_d)


def rollout(p: MPCParams, s0: np.ndarray, V: np.ndarray) -> np.ndarray:
    """States s_0..s_P (shape (P+1, 2)) under the inputs V (2P,)."""
    A_d, B_d = p.AB_d
    Vm = np.asarray(V, dtype=float).reshape(p.P, 2)
    S = np.empty((p.P + 1, 2))
    S[0] = s0
    for k in range(p.P):
        S[k + 1] = A_d @ S[k] + B_d @ Vm[k]
    return S


def lqr_rollout_guess(p: MPCParams, s0: np.ndarray) -> np.ndarray:
    """Feedback-rollout cold start (SPEC §4): v_k = clip(-K s_k, +-0.95 vmax), rolled out."""
    A_d, B_d = p.AB_d
    K = p.lqr_K
    lim = 0.95 * p.vmax
    s = np.asarray(s0, dtype=float).copy()
    V = np.empty((p.P, 2))
    for k in range(p.P):
        V[k] = np.clip(-K @ s, -lim, lim)
        s = A_d @ s + B_d @ V[k]
    return V.reshape(-1)


def cost(p: MPCParams, V: np.ndarray, s0: np.ndarray, v_prev: np.ndarray) -> float:
    """f(V; s0, v_prev) of docs/mpc_cost.md; +inf outside a barrier's domain (or for NaN)."""
    (a00, a01), (a10, a11) = p.A_d.tolist()
    (b00, b01), (b10, b11) = p.B_d.tolist()
    ws0, ws1 = p.W_s
    wd0, wd1 = p.W_delta
    r0, r1 = p.s_ref
    c0, c1 = p.c.tolist()
    vm0, vm1 = p.vmax.tolist()
    vm0s, vm1s = vm0 * vm0, vm1 * vm1
    zeta = p.zeta
    z2 = zeta * zeta
    wv2, wcp = p.w_v2, p.w_cp
    x, L = float(s0[0]), float(s0[1])
    lp, up = float(v_prev[0]), float(v_prev[1])
    vals = np.asarray(V, dtype=float).reshape(-1).tolist()
    log1p = math.log1p
    J = 0.0
    for k in range(p.P):
        lc, ua = vals[2 * k], vals[2 * k + 1]
        if not (abs(lc) < vm0 and abs(ua) < vm1):  # also catches NaN
            return math.inf
        # log(vmax^2) - log(vmax^2 - v^2) == -log1p(-v^2/vmax^2), without cancellation.
        J -= wv2 * (log1p(-lc * lc / vm0s) + log1p(-ua * ua / vm1s))
        dl, du = lc - lp, ua - up
        J += wd0 * dl * dl + wd1 * du * du
        lp, up = lc, ua
        x, L = a00 * x + a01 * L + b00 * lc + b01 * ua, a10 * x + a11 * L + b10 * lc + b11 * ua
        ex, eL = x - r0, L - r1
        J += ws0 * ex * ex + ws1 * eL * eL
        y = c0 * x + c1 * L
        if not abs(y) < zeta:
            return math.inf
        J -= wcp * log1p(-y * y / z2)
    return J


def in_domain(p: MPCParams, V: np.ndarray, s0: np.ndarray) -> bool:
    """True if V and its rollout are strictly inside every barrier."""
    Vm = np.asarray(V, dtype=float).reshape(p.P, 2)
    y = rollout(p, s0, V)[1:] @ p.c
    return bool(np.all(np.abs(Vm) < p.vmax) and np.all(np.abs(y) < p.zeta))


def gradient(p: MPCParams, V: np.ndarray, s0: np.ndarray, v_prev: np.ndarray) -> np.ndarray:
    """Exact gradient of cost() (2P,), by the adjoint recursion. V must be in the domain."""
    A_d, B_d = p.AB_d
    Vm = np.asarray(V, dtype=float).reshape(p.P, 2)
    S = rollout(p, s0, V)
    Ws, Wd = np.asarray(p.W_s), np.asarray(p.W_delta)
    c, z2 = p.c, p.zeta**2
    vm2 = p.vmax**2
    y = S[1:] @ p.c
    # dF/ds_k for k = 1..P: state tracking and capture barrier.
    dS = 2.0 * Ws * (S[1:] - np.asarray(p.s_ref)) + (p.w_cp * 2.0 * y / (z2 - y * y))[:, None] * c
    G = np.empty((p.P, 2))
    lam = np.zeros(2)
    for k in range(p.P - 1, -1, -1):  # lam = dF/ds_{k+1} (total, through later states)
        lam = dS[k] + A_d.T @ lam
        G[k] = B_d.T @ lam
    dV = np.diff(np.vstack([np.asarray(v_prev, dtype=float), Vm]), axis=0)  # v_k - v_{k-1}
    G += 2.0 * Wd * dV
    G[:-1] -= 2.0 * Wd * dV[1:]
    G += p.w_v2 * 2.0 * Vm / (vm2 - Vm * Vm)
    return G.reshape(-1)


def prediction_matrices(p: MPCParams) -> tuple[np.ndarray, np.ndarray]:
    """Phi (2P, 2), Gamma (2P, 2P) with [s_1; ...; s_P] = Phi s0 + Gamma V."""
    A_d, B_d = p.AB_d
    n = p.P
    Phi = np.empty((2 * n, 2))
    Gam = np.zeros((2 * n, 2 * n))
    Ak = np.eye(2)
    powers = []  # A_d^j B_d, j = 0..P-1
    M = B_d.copy()
    for k in range(n):
        Ak = A_d @ Ak
        Phi[2 * k:2 * k + 2] = Ak
        powers.append(M)
        M = A_d @ M
    for k in range(n):
        for j in range(k + 1):
            Gam[2 * k:2 * k + 2, 2 * j:2 * j + 2] = powers[k - j]
    return Phi, Gam


def hessian(p: MPCParams, V: np.ndarray, s0: np.ndarray, v_prev: np.ndarray) -> np.ndarray:
    """Exact Hessian of cost() (2P x 2P), condensed. V must be in the domain."""
    del v_prev  # the Hessian does not depend on it (Delta terms are quadratic)
    n = p.P
    Vm = np.asarray(V, dtype=float).reshape(n, 2)
    _, Gam = prediction_matrices(p)
    S = rollout(p, s0, V)
    y = S[1:] @ p.c
    z2 = p.zeta**2
    hy = p.w_cp * 2.0 * (z2 + y * y) / (z2 - y * y) ** 2  # d2/dy2 of -w_cp log(z^2 - y^2)
    Q = np.zeros((2 * n, 2 * n))
    cc = np.outer(p.c, p.c)
    for k in range(n):
        Q[2 * k:2 * k + 2, 2 * k:2 * k + 2] = 2.0 * np.diag(p.W_s) + hy[k] * cc
    H = Gam.T @ Q @ Gam
    Wd2 = 2.0 * np.diag(p.W_delta)
    for k in range(n):
        H[2 * k:2 * k + 2, 2 * k:2 * k + 2] += Wd2 * (2.0 if k < n - 1 else 1.0)
        if k < n - 1:
            H[2 * k:2 * k + 2, 2 * k + 2:2 * k + 4] -= Wd2
            H[2 * k + 2:2 * k + 4, 2 * k:2 * k + 2] -= Wd2
    vm2 = np.tile(p.vmax**2, n)
    v = Vm.reshape(-1)
    H[np.diag_indices(2 * n)] += p.w_v2 * 2.0 * (vm2 + v * v) / (vm2 - v * v) ** 2
    return H


def sample_capturable_state(
    p: MPCParams, rng: np.random.Generator, frac: float = 0.8
) -> np.ndarray:
    """A random s0 with |c^T s0| < frac * zeta: x_c in +-d_max, L in +-zeta, rejection."""
    while True:
        s = np.array([rng.uniform(-p.d_max, p.d_max), rng.uniform(-p.zeta, p.zeta)])
        if abs(float(p.c @ s)) < frac * p.zeta:
            return s
