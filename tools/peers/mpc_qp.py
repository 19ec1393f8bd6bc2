"""The ALIP MPC written as the QP that its barrier problem approximates (issue 14).

Same model, weights and horizon as docs/mpc_cost.md, at the nominal height z = 0.9 m:

    min  sum_{k=1..P} s_k^T W_s s_k + sum_{k=0..P-1} (v_k - v_{k-1})^T W_d (v_k - v_{k-1})
    s.t. s_{k+1} = A_d s_k + B_d v_k            (exact ZOH), s_0 given, v_{-1} = v_prev
         |v_{k,i}| <= vmax_i                    (the input barrier as a box)
         |c^T s_P| <= zeta                      (the capture barrier as a linear terminal
                                                 constraint; c = [m z w, 1], DCM form)

The log barriers' terms become hard constraints; their weights w_v2, w_cp have no QP
counterpart. Three statements of the same problem:

* ``sparse``: x = [v_0 .. v_{P-1}, s_1 .. s_P] (4P), for OSQP (its own sparse form);
* ``tiny``: TinyMPC's form, state [x_c, y, L_c prev, u_a prev] (y = c^T s, so the capture
  condition is a box on the last knot), input the change dv_k, N = P + 1 knots;
* ``condensed``: V only (2P), for the exact reference (quadprog, double).
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property

import numpy as np

from sim_bridge.baselines import mpc_problem as mp

BIG = 1e9  # "unbounded" in the box forms (finite, so float32 code can hold it)


@dataclass(frozen=True)
class MpcQP:
    P: int

    @cached_property
    def p(self) -> mp.MPCParams:
        return mp.MPCParams(P=self.P)

    @property
    def zeta(self) -> float:
        return self.p.zeta

    @property
    def vmax_ua(self) -> float:
        return float(self.p.vmax[1])

    # ---- sparse form (OSQP): 1/2 x'Hx + q'x, l <= Ax <= u ----
    @cached_property
    def sparse(self) -> tuple[np.ndarray, np.ndarray]:
        """(H (4P x 4P), A (m x 4P)); rows of A: 2P dynamics, 2P input boxes, 1 capture."""
        P, p = self.P, self.p
        A_d, B_d = p.AB_d
        n = 4 * P
        H = np.zeros((n, n))
        Ws, Wd = np.diag(p.W_s), np.diag(p.W_delta)
        for k in range(P):
            H[2 * P + 2 * k:2 * P + 2 * k + 2, 2 * P + 2 * k:2 * P + 2 * k + 2] += 2 * Ws
            H[2 * k:2 * k + 2, 2 * k:2 * k + 2] += 2 * Wd
            if k > 0:  # (v_k - v_{k-1}) terms
                H[2 * k - 2:2 * k, 2 * k - 2:2 * k] += 2 * Wd
                H[2 * k:2 * k + 2, 2 * k - 2:2 * k] -= 2 * Wd
                H[2 * k - 2:2 * k, 2 * k:2 * k + 2] -= 2 * Wd
        A = np.zeros((4 * P + 1, n))
        for k in range(P):  # s_{k+1} - A_d s_k - B_d v_k = (A_d s0 for k = 0, else 0)
            r = 2 * k
            A[r:r + 2, 2 * P + 2 * k:2 * P + 2 * k + 2] = np.eye(2)
            A[r:r + 2, 2 * k:2 * k + 2] = -B_d
            if k > 0:
                A[r:r + 2, 2 * P + 2 * k - 2:2 * P + 2 * k] = -A_d
        A[2 * P:4 * P, 0:2 * P] = np.eye(2 * P)
        A[4 * P, 4 * P - 2:4 * P] = p.c
        return H, A

    def sparse_vectors(self, s0, vp, vmax_lc: float) -> tuple[np.ndarray, ...]:
        """(q, l, u) of the sparse form for one tick."""
        P, p = self.P, self.p
        A_d, _ = p.AB_d
        q = np.zeros(4 * P)
        q[0:2] = -2 * np.diag(p.W_delta) @ np.asarray(vp, float)
        l = np.zeros(4 * P + 1)
        u = np.zeros(4 * P + 1)
        l[0:2] = u[0:2] = A_d @ np.asarray(s0, float)
        vm = np.tile([vmax_lc, self.vmax_ua], P)
        l[2 * P:4 * P], u[2 * P:4 * P] = -vm, vm
        l[4 * P], u[4 * P] = -self.zeta, self.zeta
        return q, l, u

    # ---- TinyMPC form ----
    @cached_property
    def tiny(self) -> dict[str, np.ndarray]:
        """Abar (4x4), Bbar (4x2), Qbar (4x4, full: W_s in the [x_c, y] coordinates),
        R (2), and T (2x2) with [x_c, y] = T [x_c, L]."""
        p = self.p
        A_d, B_d = p.AB_d
        a = p.m * p.z * p.omega
        T = np.array([[1.0, 0.0], [a, 1.0]])
        Ti = np.linalg.inv(T)
        At, Bt = T @ A_d @ Ti, T @ B_d
        Abar = np.block([[At, Bt], [np.zeros((2, 2)), np.eye(2)]])
        Bbar = np.vstack([Bt, np.eye(2)])
        Qs = Ti.T @ np.diag(p.W_s) @ Ti
        Qbar = np.zeros((4, 4))
        Qbar[:2, :2] = Qs
        return {"A": Abar, "B": Bbar, "Q": Qbar, "R": np.array(p.W_delta, float), "T": T}

    # ---- condensed form and the exact reference ----
    @cached_property
    def condensed(self) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(G, Phi, Gam, D): G the (2P x 2P) Hessian of 1/2 V'GV + g'V; S = Phi s0 + Gam V."""
        p = self.p
        Phi, Gam = mp.prediction_matrices(p)
        W = np.kron(np.eye(self.P), np.diag(p.W_s))
        D = np.eye(2 * self.P) - np.eye(2 * self.P, k=-2)  # V -> [v_k - v_{k-1}]
        Wd = np.kron(np.eye(self.P), np.diag(p.W_delta))
        G = 2 * (Gam.T @ W @ Gam + D.T @ Wd @ D)
        return G, Phi, Gam, D

    def reference(self, s0, vp, vmax_lc: float) -> np.ndarray | None:
        """Exact QP solution V (2P) by quadprog (dual active set, double); None if the
        constraints are inconsistent (the capture condition cannot be met)."""
        import quadprog
        p = self.p
        G, Phi, Gam, D = self.condensed
        s0, vp = np.asarray(s0, float), np.asarray(vp, float)
        W = np.kron(np.eye(self.P), np.diag(p.W_s))
        Wd = np.kron(np.eye(self.P), np.diag(p.W_delta))
        e = np.zeros(2 * self.P)
        e[0:2] = vp  # D V - e = [v_k - v_{k-1}]
        g = 2 * (Gam.T @ W @ (Phi @ s0) - D.T @ Wd @ e)
        cP = p.c @ Gam[-2:]  # c^T s_P = c^T Phi_P s0 + cP V
        y0 = float(p.c @ Phi[-2:] @ s0)
        vm = np.tile([vmax_lc, self.vmax_ua], self.P)
        # quadprog: min 1/2 x'Gx - a'x, C'x >= b
        C = np.vstack([np.eye(2 * self.P), -np.eye(2 * self.P), cP, -cP])
        b = np.concatenate([-vm, -vm, [-self.zeta - y0, -self.zeta + y0]])
        try:
            return quadprog.solve_qp(G, -g, C.T.copy(), b, 0)[0]
        except ValueError:
            return None
