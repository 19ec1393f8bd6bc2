"""Can any trajectory recover a RIST initial state? (SPEC sections 2 and 9)

For one RIST run (q0, qd0) -- run i of a bench scenario, drawn by the bench's own
sim_bridge.scenario.load(path).draw(i) (numpy generator seeded with [scenario seed, i]),
or an explicit --state -- this asks
whether some trajectory of the full TPM, respecting the torque limits, the three foot
conditions (f_z >= 0, |f_x| <= mu f_z, |tau_ankle| <= d_max f_z with f = m (c_dd + g z)),
the joint limits and the links above ground, reaches the nominal stance at rest within T.

Transcription as in tools/physical_limit.py: joint accelerations linear between N + 1
nodes, so q and qd integrate exactly; torques by inverse dynamics, every path constraint
at the nodes and at the interval midpoints, re-checked afterwards at the quarter points.

Three NLPs per run and horizon (one NLP structure, the relaxations are bounds):
  1. d_req: the smallest foot half-length d (free, other constraints hard) for which a
     trajectory exists. Recoverable iff d_req <= d_max = 0.1 m. Always feasible, so IPOPT
     converges to a (local) minimum; several initial guesses are tried.
  2. hard: d = d_max, warm-started from 1's solution, minimising the integral of |qdd|^2
     (a smooth, effort-like recovery whose strategy is reported); IPOPT status.
  3. slack: if 2 fails, the smallest weighted relaxation of every constraint group
     (d, mu, f_z, torque, joint limits, link heights), which is more trustworthy than an
     IPOPT 'infeasible' status.
A longer horizon is solved only if the shorter one fails (otherwise holding the stance
at rest afterwards is feasible; --solve-all solves it anyway). It is warm-started from
the shorter solution padded with rest, among other starts.

Usage: python tools/recoverability.py --runs 47 166 98 [--scenario tests/scenarios/rist.toml]
                                     [--T 3 10] [--N 150]
       python tools/recoverability.py --state q0a q0b q0c qd0a qd0b qd0c [--T 3]
--runs are the scenario's run indices (--seeds is an alias). N is the number of intervals
per 3 s (h = 3 / N s for every horizon). Last line: JSON (with --json, also rewritten to
the file after every run, so an interrupted sweep keeps what it finished).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
sys.path.insert(1, str(Path(__file__).resolve().parents[1]))
from tpm_casadi import TpmModel, TpmParams, build_model, nominal_stance  # noqa: E402

# Relaxation variables, in this order: foot half-length [m], friction coefficient [-],
# f_z floor [x m g], torque limit [N m], joint limits [rad], link heights [m].
SIGMA_NAMES = ("d", "mu", "fz", "tau", "qlim", "height")
SIGMA_SCALE = np.array([0.1, 0.8, 1.0, 250.0, 1.0, 1.0])  # weights are 1 / scale
# Tightening for the MuJoCo replay: 2 mm of foot, 0.01 of mu, 1 % m g of f_z, 2 N m,
# 5 mrad of joint range, 1 cm of link height.
MARGIN = {"d": -0.002, "mu": -0.01, "fz": -0.01, "tau": -2.0, "qlim": -0.005, "height": -0.01}
SETTLE = (0.005, 0.005, 0.01)  # SPEC section 9 pass band: x_c, h, torso [m, m, rad]


DEFAULT_SCENARIO = Path(__file__).resolve().parents[1] / "tests" / "scenarios" / "rist.toml"


def bench_state(scenario, index: int) -> tuple[np.ndarray, np.ndarray]:
    """Run `index` of a bench scenario: the bench's own draw (Scenario.draw(index))."""
    spec = scenario.draw(index)
    return np.array(spec.q0, dtype=float), np.array(spec.qd0, dtype=float)


def check_nominal(p: TpmParams, tol: float = 1e-9) -> float:
    """|nominal_stance - sim_bridge NOMINAL_Q|_inf; raises if above tol (the terminal
    state of the NLP must be the stance the bench draws around)."""
    from sim_bridge.plant import NOMINAL_Q  # noqa: PLC0415 (needs the repo root)

    err = float(np.abs(nominal_stance(p) - NOMINAL_Q).max())
    if err > tol:
        raise SystemExit(f"nominal_stance differs from sim_bridge NOMINAL_Q by {err:.3e} rad "
                         f"(> {tol:g})")
    return err


def momentum_function(p: TpmParams) -> ca.Function:
    """(q, qd) -> [x_c, z_c, xd_c, zd_c, L, L_c]; L about the ankle and L_c about the COM,
    both about +y (ALIP convention: L = m (z xd - x zd) + ..., a CCW theta_dot counts -)."""
    q, qd = ca.SX.sym("q", 3), ca.SX.sym("qd", 3)
    th = ca.vertcat(q[0], q[0] + q[1], q[0] + q[1] + q[2])
    thd = ca.jtimes(th, q, qd)
    u = [ca.vertcat(ca.cos(th[i]), ca.sin(th[i])) for i in range(3)]
    l1, l2, l3 = p.lengths
    knee = l1 * u[0]
    hip = knee + l2 * u[1]
    pts = [0.5 * l1 * u[0], knee + 0.5 * l2 * u[1], hip + 0.5 * l3 * u[2]]
    m = p.masses
    mt = p.m_total
    c = sum(m[i] * pts[i] for i in range(3)) / mt
    cd = ca.jtimes(c, q, qd)
    L = 0
    for i in range(3):
        v = ca.jtimes(pts[i], q, qd)
        L += m[i] * (pts[i][1] * v[0] - pts[i][0] * v[1]) - p.inertia * thd[i]
    Lc = L - mt * (c[1] * cd[0] - c[0] * cd[1])
    return ca.Function("mom", [q, qd], [ca.vertcat(c, cd, L, Lc)])


@dataclass
class CaptureInfo:
    """Initial-state quantities and the ankle-only analytic test."""

    x_c: float  # [m]
    z_c: float  # [m]
    xd_c: float  # [m/s]
    L: float  # about the ankle, +y [kg m^2/s]
    L_c: float  # about the COM, +y [kg m^2/s]
    cp: float  # x_c + L / (m z omega) [m]
    cp_lip: float  # x_c + xd_c / omega (ignores L_c) [m]
    ankle_only_ok: bool  # |cp| < d_max: capturable with the CoP alone, z constant


def capture_info(mom: ca.Function, p: TpmParams, q0, qd0) -> CaptureInfo:
    x, z, xd, _, L, Lc = (float(v) for v in np.array(mom(q0, qd0)).ravel())
    w = math.sqrt(p.g / z)
    cp = x + L / (p.m_total * z * w)
    return CaptureInfo(x, z, xd, L, Lc, cp, x + xd / w, abs(cp) < p.d_max)


@dataclass(frozen=True)
class Config:
    n_per_3s: int = 150  # intervals per 3 s of horizon
    reg_weight: float = 1e-6  # acceleration regulariser in the d_req / slack solves
    hard_reg_weight: float = 1.0  # hard solve: minimum integral of |qdd|^2 (smooth, effort-like)
    max_iter: int = 3000
    tol: float = 1e-8
    print_level: int = 0


class RecoveryNlp:
    """One horizon's NLP; q0, qd0 and the relaxation weights are parameters."""

    def __init__(self, horizon_s: float, cfg: Config, mdl: TpmModel):
        self.T = horizon_s
        self.N = N = max(10, int(round(cfg.n_per_3s * horizon_s / 3.0)))
        self.h = h = horizon_s / N
        self.mdl = mdl
        p = self.p = mdl.p
        self.q_nom = nominal_stance(p)

        S = ca.SX.sym("S", 6)
        Q, V, A = (ca.SX.sym(n, 3, N + 1) for n in "QVA")
        par = ca.SX.sym("par", 6 + 6 + 1)  # q0, qd0, weights on S, regulariser weight
        q0, qd0, wS, w_reg = par[0:3], par[3:6], par[6:12], par[12]

        g, lbg, ubg = [], [], []

        def eq(expr):
            g.append(ca.vec(expr))
            lbg.extend([0.0] * g[-1].numel())
            ubg.extend([0.0] * g[-1].numel())

        a0, a1 = A[:, :-1], A[:, 1:]
        eq(V[:, 1:] - V[:, :-1] - h / 2 * (a0 + a1))
        eq(Q[:, 1:] - Q[:, :-1] - h * V[:, :-1] - h * h / 6 * (2 * a0 + a1))
        eq(Q[:, 0] - q0)
        eq(V[:, 0] - qd0)
        eq(Q[:, N] - self.q_nom)
        eq(V[:, N])

        qs, vs, as_, ss = (ca.SX.sym(n, k) for n, k in (("q", 3), ("v", 3), ("a", 3), ("s", 6)))
        gp, self.labels = self._path(qs, vs, as_, ss)
        self.path_fun = ca.Function("path", [qs, vs, as_, ss], [gp])
        Gn = self.path_fun.map(N + 1)(Q, V, A, ca.repmat(S, 1, N + 1))
        Qm, Vm, Am = _interp(Q[:, :-1], V[:, :-1], a0, a1, h, h / 2)
        Gm = self.path_fun.map(N)(Qm, Vm, Am, ca.repmat(S, 1, N))
        for G in (Gn, Gm):
            g.append(ca.vec(G))
            lbg.extend([-ca.inf] * G.numel())
            ubg.extend([0.0] * G.numel())

        reg = ca.sumsqr(A) * h / (horizon_s * 100.0)
        obj = ca.dot(wS, S / SIGMA_SCALE) + w_reg * reg
        x = ca.vertcat(S, ca.vec(Q), ca.vec(V), ca.vec(A))
        self.nx = x.shape[0]
        opts = {"ipopt.print_level": cfg.print_level, "ipopt.max_iter": cfg.max_iter,
                "ipopt.tol": cfg.tol, "ipopt.acceptable_tol": 1e-6,
                "ipopt.mu_strategy": "adaptive", "ipopt.linear_solver": "mumps",
                "print_time": False}
        self.solver = ca.nlpsol("recover", "ipopt",
                                {"x": x, "f": obj, "g": ca.vertcat(*g), "p": par}, opts)
        self.lbg, self.ubg = np.array(lbg), np.array(ubg)
        self.reg_weight = cfg.reg_weight

    def _path(self, q, v, a, s):
        """Path constraints g <= 0 at one node with relaxations s (0: the real problem)."""
        p, mdl = self.p, self.mdl
        tau = mdl.tau_id(q, v, a)
        f = mdl.grf(q, v, a)
        fx, fz = f[0], f[1]
        z = mdl.points(q)[1, :].T
        d, mu, tmax = p.d_max + s[0], p.mu + s[1], p.tau_max + s[3]
        qmin, qmax = np.array(p.q_min), np.array(p.q_max)
        g = [tau - tmax, -tau - tmax,
             -fz - s[2] * p.m_total * p.g,
             fx - mu * fz, -fx - mu * fz,
             tau[0] - d * fz, -tau[0] - d * fz,
             -z - s[5],
             q - qmax - s[4], qmin - q - s[4]]
        labels = ([f"tau{i}_max" for i in range(3)] + [f"tau{i}_min" for i in range(3)]
                  + ["fz_min", "fric_pos", "fric_neg", "cop_pos", "cop_neg",
                     "knee_z", "hip_z", "head_z"]
                  + [f"q{i}_max" for i in range(3)] + [f"q{i}_min" for i in range(3)])
        return ca.vertcat(*g), labels

    # -- packing ---------------------------------------------------------------------
    def pack(self, S, Q, V, A) -> np.ndarray:
        return np.concatenate([S, Q.ravel(), V.ravel(), A.ravel()])

    def unpack(self, x: np.ndarray):
        n = 3 * (self.N + 1)
        return (x[:6], x[6:6 + n].reshape(-1, 3), x[6 + n:6 + 2 * n].reshape(-1, 3),
                x[6 + 2 * n:].reshape(-1, 3))

    def blend_guess(self, q0, qd0, t_blend: float) -> np.ndarray:
        """Cubic Hermite from (q0, qd0) to (q_nom, 0) over t_blend, then at rest."""
        t = np.linspace(0.0, self.T, self.N + 1)
        tb = min(t_blend, self.T)
        s = np.clip(t / tb, 0.0, 1.0)[:, None]
        inside = (t < tb)[:, None]
        dq = (q0 - self.q_nom)[None, :]
        vq = qd0[None, :]
        phi, dphi, ddphi = 1 - 3 * s**2 + 2 * s**3, (-6 * s + 6 * s**2) / tb, (-6 + 12 * s) / tb**2
        psi, dpsi, ddpsi = tb * (s - 2 * s**2 + s**3), 1 - 4 * s + 3 * s**2, (-4 + 6 * s) / tb
        Q = self.q_nom + dq * phi + vq * psi
        V = (dq * dphi + vq * dpsi) * inside
        A = (dq * ddphi + vq * ddpsi) * inside
        return self.pack(np.zeros(6), Q, V, A)

    def padded_guess(self, other: "RecoveryNlp", x_other: np.ndarray) -> np.ndarray:
        """A shorter horizon's solution (same h) followed by rest at the nominal stance."""
        S, Q, V, A = other.unpack(x_other)
        n_pad = self.N - other.N
        Q = np.vstack([Q, np.tile(self.q_nom, (n_pad, 1))])
        V = np.vstack([V, np.zeros((n_pad, 3))])
        A = np.vstack([A[:-1], np.zeros((n_pad + 1, 3))])  # rest is reached with a = 0
        return self.pack(S, Q, V, A)

    def solve(self, q0, qd0, x0: np.ndarray, free: tuple[str, ...], d_min: float = 0.0,
              w_reg: float | None = None, fixed: dict[str, float] | None = None):
        """Solve with the named relaxations free (>= 0; d may go down to d_min - d_max).

        w_reg weights the acceleration regulariser (default: Config.reg_weight, tiny).
        fixed sets relaxations to given values (negative: a tightened constraint)."""
        lbx = np.full(self.nx, -np.inf)
        ubx = np.full(self.nx, np.inf)
        n = 3 * (self.N + 1)
        lbx[:6] = ubx[:6] = 0.0
        w = np.zeros(6)
        for name in free:
            i = SIGMA_NAMES.index(name)
            lbx[i], ubx[i], w[i] = 0.0, 10.0 * SIGMA_SCALE[i], 1.0
        if "d" in free:
            lbx[0] = d_min - self.p.d_max
        for name, val in (fixed or {}).items():
            i = SIGMA_NAMES.index(name)
            lbx[i] = ubx[i] = val
        # Joint limits live in the path constraints (relaxable); keep a loose box for IPOPT.
        lbx[6:6 + n] = np.tile(np.array(self.p.q_min) - 1.0, self.N + 1)
        ubx[6:6 + n] = np.tile(np.array(self.p.q_max) + 1.0, self.N + 1)
        x0 = np.clip(x0, lbx, ubx)
        t0 = time.perf_counter()
        sol = self.solver(x0=x0, lbx=lbx, ubx=ubx, lbg=self.lbg, ubg=self.ubg,
                          p=np.concatenate([q0, qd0, w, [self.reg_weight if w_reg is None
                                                         else w_reg]]))
        st = self.solver.stats()
        return (np.array(sol["x"]).ravel(), st["return_status"], int(st["iter_count"]),
                time.perf_counter() - t0)


def _interp(q0, v0, a0, a1, h: float, s: float):
    """State at time s in [0, h] of an interval with linear acceleration a0 -> a1."""
    da = (a1 - a0) / h
    return (q0 + s * v0 + s * s / 2 * a0 + s**3 / 6 * da, v0 + s * a0 + s * s / 2 * da,
            a0 + s * da)


@dataclass
class Check:
    """Independent numeric re-check at d = d_max, all relaxations zero."""

    viol_nodes: float  # largest violation at the nodes (SI units of each constraint)
    viol_mid: float
    viol_quarter: float  # never constrained
    worst: str
    defect: float
    boundary_err: float  # initial and terminal state errors


@dataclass
class Strategy:
    """What the trajectory does (excursions from the nominal stance)."""

    torso_min_rad: float  # min and max of theta_torso - pi/2 (negative: pitched forward)
    torso_max_rad: float
    z_min_m: float
    z_max_m: float
    x_min_m: float
    x_max_m: float
    Lc_min: float  # centroidal angular momentum about +y [kg m^2/s]
    Lc_max: float
    fz_min_mg: float  # f_z / (m g)
    fz_max_mg: float
    cop_min_m: float  # tau_ankle / f_z
    cop_max_m: float
    cop_sat_s: float  # time with |CoP| > 0.98 d_max [s]
    tau_peak: list[float]  # per joint [N m]
    settle_s: float  # last time outside the SPEC pass band (x_c, h, torso)


def check_and_describe(nlp: RecoveryNlp, mom: ca.Function, x: np.ndarray, q0, qd0,
                       ) -> tuple[Check, Strategy]:
    p, h = nlp.p, nlp.h
    _, Q, V, A = nlp.unpack(x)
    zero = np.zeros(6)

    def viol(q, v, a):
        gv = np.array(nlp.path_fun(q, v, a, zero)).ravel()
        k = int(np.argmax(gv))
        return max(0.0, float(gv[k])), nlp.labels[k]

    vn = [viol(Q[k], V[k], A[k]) for k in range(nlp.N + 1)]
    vm = [viol(*_interp(Q[k], V[k], A[k], A[k + 1], h, h / 2)) for k in range(nlp.N)]
    vq = [viol(*_interp(Q[k], V[k], A[k], A[k + 1], h, s)) for k in range(nlp.N)
          for s in (0.25 * h, 0.75 * h)]
    worst = max(vn + vm + vq)
    dv = V[1:] - V[:-1] - h / 2 * (A[:-1] + A[1:])
    dq = Q[1:] - Q[:-1] - h * V[:-1] - h * h / 6 * (2 * A[:-1] + A[1:])
    berr = max(np.abs(Q[0] - q0).max(), np.abs(V[0] - qd0).max(),
               np.abs(Q[-1] - nlp.q_nom).max(), np.abs(V[-1]).max())
    chk = Check(max(v[0] for v in vn), max(v[0] for v in vm), max(v[0] for v in vq),
                worst[1] if worst[0] > 0 else "-",
                float(max(np.abs(dv).max(), np.abs(dq).max())), float(berr))

    M = np.array(mom.map(nlp.N + 1)(Q.T, V.T)).T  # (N+1, 6)
    tau = np.array(nlp.mdl.tau_id.map(nlp.N + 1)(Q.T, V.T, A.T)).T
    f = np.array(nlp.mdl.grf.map(nlp.N + 1)(Q.T, V.T, A.T)).T
    mg = p.m_total * p.g
    cop = tau[:, 0] / np.maximum(f[:, 1], 1e-9)
    torso = Q.sum(axis=1) - math.pi / 2
    t = np.linspace(0.0, nlp.T, nlp.N + 1)
    out = ((np.abs(M[:, 0]) > SETTLE[0]) | (np.abs(M[:, 1] - p.h_nom) > SETTLE[1])
           | (np.abs(torso) > SETTLE[2]))
    settle = float(t[np.nonzero(out)[0].max()]) if out.any() else 0.0
    strat = Strategy(
        float(torso.min()), float(torso.max()), float(M[:, 1].min()), float(M[:, 1].max()),
        float(M[:, 0].min()), float(M[:, 0].max()), float(M[:, 5].min()),
        float(M[:, 5].max()), float(f[:, 1].min() / mg), float(f[:, 1].max() / mg),
        float(cop.min()), float(cop.max()),
        float(h * np.count_nonzero(np.abs(cop) > 0.98 * p.d_max)),
        np.abs(tau).max(axis=0).round(1).tolist(), settle)
    return chk, strat


@dataclass
class HorizonResult:
    horizon_s: float
    N: int
    d_req_m: float  # smallest foot half-length that admits a recovery (best of the starts)
    d_req_status: str
    d_req_starts: list[tuple[str, float, str]]  # (initial guess, d_req, IPOPT status)
    hard_status: str
    hard_iters: int
    recoverable: bool  # hard solve converged and the re-check is clean
    slack: dict | None  # weighted multi-relaxation minimum, when the hard solve fails
    check: Check | None
    strategy: Strategy | None
    solve_time_s: float
    x: np.ndarray = field(repr=False, default=None)
    x_dreq: np.ndarray = field(repr=False, default=None)
    mujoco: MujocoReplay | None = None


def solve_horizon(nlp: RecoveryNlp, mom, q0, qd0, starts: list[tuple[str, np.ndarray]],
                  hard_w: float = 1.0) -> HorizonResult:
    """d_req from each start, hard feasibility from the best, slack if that fails."""
    p = nlp.p
    t_total = 0.0
    best = None
    runs = []
    for name, x0 in starts:
        xs, st, _, dt = nlp.solve(q0, qd0, x0, ("d",))
        t_total += dt
        d_req = p.d_max + float(xs[0])
        runs.append((name, d_req, st))
        if st in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and (
                best is None or d_req < best[0]):
            best = (d_req, st, xs)
    if best is None:  # no start converged: keep the last point as a warm start
        best = (math.inf, runs[-1][2], xs)
    d_req, d_st, x_d = best
    xh, hst, hit, dt = nlp.solve(q0, qd0, x_d, (), w_reg=hard_w)
    t_total += dt
    chk, strat = check_and_describe(nlp, mom, xh, q0, qd0)
    ok = hst in ("Solve_Succeeded", "Solved_To_Acceptable_Level") and max(
        chk.viol_nodes, chk.viol_mid) < 1e-4 and chk.boundary_err < 1e-6
    slack = None
    x_out = xh
    if not ok:
        xs, sst, _, dt = nlp.solve(q0, qd0, x_d, SIGMA_NAMES)
        t_total += dt
        slack = {"status": sst, **{n: float(v) for n, v in zip(SIGMA_NAMES, xs[:6])}}
        _, strat = check_and_describe(nlp, mom, xs, q0, qd0)
        chk = None
        x_out = x_d
    return HorizonResult(nlp.T, nlp.N, d_req, d_st, runs, hst, hit, ok, slack, chk,
                         strat, t_total, x_out, x_d)


@dataclass
class MujocoReplay:
    """The trajectory tracked on the bench's MuJoCo plant (models/tpm.xml, 1 ms steps)."""

    source: str  # which NLP solution was replayed ("margin": solved with tightened limits)
    tipped_steps: int  # bench foot checks (with the bench tolerances)
    slipped_steps: int
    limit_steps: int  # steps with a joint within 1e-3 rad of a limit
    cop_max_m: float  # max |tau_ankle| / f_z from the plant's measured ground force
    fric_max: float  # max |f_x| / f_z
    track_err_max_rad: float
    final_err: list[float]  # |x_c|, |z_c - h|, |torso - pi/2| at the end of the hold [m, m, rad]
    tau_peak: list[float]


def mujoco_replay(nlp: RecoveryNlp, x: np.ndarray, q0, qd0, source: str,
                  hold_s: float = 1.0, kp: float = 100.0, kd: float = 20.0) -> MujocoReplay:
    """Computed-torque tracking of the NLP trajectory on the MuJoCo plant, then a hold.

    tau = tau_id(q, qd, a_ref + kp e + kd e_dot) with the exact reference of the
    piecewise-linear-acceleration transcription; the feedback only absorbs the 1 ms
    zero-order hold and the model round-off. The plant's foot checks are the bench's.
    """
    from sim_bridge.plant import Plant, PlantConfig  # noqa: PLC0415 (needs the repo root)

    plant = Plant(PlantConfig())
    p, h, mdl = nlp.p, nlp.h, nlp.mdl
    _, Q, V, A = nlp.unpack(x)
    meas = plant.reset(q0, qd0)
    n_steps = int(round((nlp.T + hold_s) / plant.dt))
    tipped = slipped = limits = 0
    cop = fric = err = 0.0
    taus = []
    for i in range(n_steps):
        t = i * plant.dt
        if t < nlp.T:
            k = min(int(t / h), nlp.N - 1)
            qr, vr, ar = _interp(Q[k], V[k], A[k], A[k + 1], h, t - k * h)
        else:
            qr, vr, ar = nlp.q_nom, np.zeros(3), np.zeros(3)
        q, qd = meas.q_true, meas.qd_true
        err = max(err, float(np.abs(qr - q).max()))
        a_cmd = ar + kp * (qr - q) + kd * (vr - qd)
        tau = np.array(mdl.tau_id(q, qd, a_cmd)).ravel()
        rep, meas = plant.step(tau)
        taus.append(rep.tau_applied)
        tipped += rep.tipped
        slipped += rep.slipped
        limits += bool(meas.limit_hit.any())
        fz = max(float(rep.f_ground[1]), 1e-9)
        cop = max(cop, abs(float(rep.tau_applied[0])) / fz)
        fric = max(fric, abs(float(rep.f_ground[0])) / fz)
    fin = [abs(float(meas.com[0])), abs(float(meas.com[1]) - p.h_nom),
           abs(float(meas.torso) - math.pi / 2)]
    return MujocoReplay(source, tipped, slipped, limits, cop, fric, err, fin,
                        np.abs(np.array(taus)).max(axis=0).round(1).tolist())


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    src = ap.add_mutually_exclusive_group()
    src.add_argument("--runs", "--seeds", dest="runs", type=int, nargs="+", default=None,
                     help="run indices of --scenario, drawn with the bench's Scenario.draw "
                          "(default: 0 1 2)")
    src.add_argument("--state", type=float, nargs=6, default=None,
                     metavar=("Q0A", "Q0B", "Q0C", "QD0A", "QD0B", "QD0C"),
                     help="an explicit initial state (q0 [rad], qd0 [rad/s]) instead")
    ap.add_argument("--scenario", type=Path, default=DEFAULT_SCENARIO,
                    help="bench scenario whose runs are drawn (default tests/scenarios/rist.toml)")
    ap.add_argument("--T", type=float, nargs="+", default=[3.0, 10.0],
                    help="horizons [s], ascending; each warm-starts the next")
    ap.add_argument("--N", type=int, default=150, help="intervals per 3 s of horizon")
    ap.add_argument("--json", type=Path, default=None, help="also write the JSON here")
    ap.add_argument("--save-traj", type=Path, default=None,
                    help="write the trajectories (t, q, qd, qdd per run and horizon) to this .npz")
    ap.add_argument("--solve-all", action="store_true",
                    help="solve the longer horizons even when a shorter one recovered")
    ap.add_argument("--mujoco", action="store_true",
                    help="replay each recovery on the bench's MuJoCo plant (foot checks)")
    ap.add_argument("--verbose", action="store_true", help="IPOPT output")
    args = ap.parse_args(argv)
    sys.stdout.reconfigure(line_buffering=True)  # progress lines while the solves run

    cfg = Config(n_per_3s=args.N, print_level=5 if args.verbose else 0)
    mdl = build_model()
    p = mdl.p
    mom = momentum_function(p)
    nom_err = check_nominal(p)
    if args.state is not None:
        cases = [("state", np.array(args.state[:3]), np.array(args.state[3:]))]
        src_desc = {"state": list(args.state)}
    else:
        from sim_bridge.scenario import load  # noqa: PLC0415 (needs the repo root)

        scen = load(args.scenario)
        runs = args.runs if args.runs is not None else [0, 1, 2]
        bad = [i for i in runs if not 0 <= i < scen.runs]
        if bad:
            raise SystemExit(f"run indices {bad} outside 0..{scen.runs - 1} of {args.scenario}")
        cases = [(str(i), *bench_state(scen, i)) for i in runs]
        src_desc = {"scenario": str(args.scenario), "scenario_seed": scen.seed,
                    "draw": "sim_bridge.scenario.load(scenario).draw(run)"}
    horizons = sorted(args.T)
    nlps = [RecoveryNlp(T, cfg, mdl) for T in horizons]
    print(f"RIST recoverability: horizons {horizons} s, h = {3.0 / args.N:.4f} s, "
          f"d_max = {p.d_max} m, mu = {p.mu}; |nominal_stance - NOMINAL_Q| = {nom_err:.1e}")
    hdr = (f"{'run':>5} {'cp [m]':>7} {'cpLIP':>7} {'ank':>4} {'T[s]':>5} {'d_req':>7} "
           f"{'hard':>5} {'viol':>8} {'settle':>6} {'torso[rad]':>13} {'z_c [m]':>11} "
           f"{'fz/mg':>9} {'Lc':>11} {'t_sat':>5} {'time':>5}")
    print(hdr)
    print("-" * len(hdr))
    out: dict = {"horizons_s": horizons, "N_per_3s": args.N, "d_max_m": p.d_max, **src_desc,
                 "nominal_err_rad": nom_err, "runs": {}}
    trajs: dict = {}
    for run, q0, qd0 in cases:
        ci = capture_info(mom, p, q0, qd0)
        rec: dict = {"q0": q0.tolist(), "qd0": qd0.tolist(), "capture": asdict(ci)}
        prev = None
        for nlp in nlps:
            if prev is not None and prev[1].recoverable and not args.solve_all:
                # Recovered within a shorter horizon: holding the nominal stance at rest
                # afterwards (tau = G(q_nom), f = (0, m g), tau_ankle = 0) is feasible.
                rec[f"T{nlp.T:g}"] = {"horizon_s": nlp.T, "recoverable": True,
                                      "implied_by_T": prev[0].T}
                print(f"{run:>5} {'':>20} {nlp.T:5.1f}  implied by the {prev[0].T:g} s "
                      f"solution (then hold the stance at rest)")
                continue
            starts = [("blend1.0", nlp.blend_guess(q0, qd0, 1.0)),
                      ("blend2.0", nlp.blend_guess(q0, qd0, min(2.0, 0.8 * nlp.T)))]
            if prev is not None:
                starts.insert(0, ("padded", nlp.padded_guess(prev[0], prev[1].x)))
            r = solve_horizon(nlp, mom, q0, qd0, starts, cfg.hard_reg_weight)
            prev = (nlp, r)
            if args.mujoco and r.recoverable:
                # The hard solution rides on its bounds (CoP, joint limits); the bench
                # counts a joint within 1e-3 rad of a limit as a touch. Replay a solution
                # with tightened constraints so that tracking round-off cannot cross them.
                xm, mst, _, _ = nlp.solve(q0, qd0, r.x, (), w_reg=cfg.hard_reg_weight,
                                          fixed=MARGIN)
                ok_m = mst in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
                r.mujoco = mujoco_replay(nlp, xm if ok_m else r.x, q0, qd0,
                                         "margin" if ok_m else "hard")
            s = r.strategy
            viol = (f"{max(r.check.viol_nodes, r.check.viol_mid, r.check.viol_quarter):8.1e}"
                    if r.check else "   slack")
            ank = "ok" if ci.ankle_only_ok else "NO"
            print(f"{run:>5} {ci.cp:7.4f} {ci.cp_lip:7.4f} {ank:>4} "
                  f"{nlp.T:5.1f} {r.d_req_m:7.4f} {'yes' if r.recoverable else 'NO':>5} {viol} "
                  f"{s.settle_s:6.2f} {s.torso_min_rad:+6.3f}/{s.torso_max_rad:+6.3f} "
                  f"{s.z_min_m:5.3f}/{s.z_max_m:5.3f} {s.fz_min_mg:4.2f}/{s.fz_max_mg:4.2f} "
                  f"{s.Lc_min:+5.2f}/{s.Lc_max:+5.2f} {s.cop_sat_s:5.2f} {r.solve_time_s:5.1f}")
            d = asdict(r)
            d.pop("x")
            d.pop("x_dreq")
            if args.save_traj is not None:
                _, Q, V, A = nlp.unpack(r.x)
                trajs[f"r{run}_T{nlp.T:g}"] = np.stack([Q, V, A])
            rec[f"T{nlp.T:g}"] = d
            if r.mujoco is not None:
                mj = r.mujoco
                print(f"     MuJoCo replay ({mj.source}): tipped {mj.tipped_steps}, slipped "
                      f"{mj.slipped_steps}, limit {mj.limit_steps} steps; max CoP "
                      f"{mj.cop_max_m:.4f} m, max |fx|/fz {mj.fric_max:.3f}, track err "
                      f"{mj.track_err_max_rad:.1e} rad, final err "
                      f"{', '.join(f'{e:.1e}' for e in mj.final_err)}")
        out["runs"][run] = rec
        if args.json is not None:  # after every run: an interrupted sweep keeps its results
            args.json.parent.mkdir(parents=True, exist_ok=True)
            args.json.write_text(json.dumps(out) + "\n")
    if args.save_traj is not None:
        np.savez(args.save_traj, **trajs)
    print(json.dumps(out))
    return 0


if __name__ == "__main__":
    sys.exit(main())
