"""The firmware core against independent references, through the ctypes binding.

- model (bc_model): D, H, COM, COM Jacobian against MuJoCo on models/tpm.xml; Jc_dot qd,
  L_c, its Jacobian A_L and A_L_dot qd against direct computations from MuJoCo's body
  positions and velocities (finite differences along qd for the _dot terms).
- dense QP (bc_qp): against quadprog and proxsuite on random strictly convex problems and
  on the ID-QP's own problems, with the KKT conditions checked explicitly.
- MPC (bc_mpc): the cold-started Newton optimum against CasADi + IPOPT on the same cost.
- closed loop: the controller balancing the MuJoCo TPM for 5 s.

Tolerances. double: model 1e-11 relative (finite-difference terms 1e-8); QP 1e-6
absolute; MPC cost 1e-8 relative. float: model 2e-6 relative (5e-5 of the natural scale
for the cancellation-prone L_c and A_L_dot qd); QP 1e-3; MPC cost 1e-4 relative (float32
resolves the gradient of an O(1e3) cost only to ~1e-2, and the cost is flat to ~3e-3 in
its weakest direction, so float V is not compared). Float QP multipliers 5e-2 relative.
"""
from __future__ import annotations

import math
from pathlib import Path

import mujoco
import numpy as np
import pytest
import quadprog
from proxsuite import proxqp

from sim_bridge import core
from sim_bridge.baselines import ipopt_mpc as im
from sim_bridge.baselines import mpc_problem as mp

REPO = Path(__file__).resolve().parents[2]
MODEL = REPO / "models" / "tpm.xml"
PRECISIONS = ("double", "float")
MASS = np.array([5.0, 5.0, 30.0])
INERTIA = 1e-6  # rotational inertia of each link about y (kg m^2)


# ------------------------------------------------------------------ MuJoCo reference

class MjRef:
    """MuJoCo quantities of the TPM at one (q, qd), in the x-z plane."""

    def __init__(self) -> None:
        self.m = mujoco.MjModel.from_xml_path(str(MODEL))
        self.d = mujoco.MjData(self.m)

    def eval(self, q: np.ndarray, qd: np.ndarray) -> dict:
        m, d = self.m, self.d
        d.qpos[:] = q
        d.qvel[:] = qd
        mujoco.mj_forward(m, d)
        D = np.zeros((3, 3))
        mujoco.mj_fullM(m, D, d.qM)
        jc = np.zeros((3, 3))
        mujoco.mj_jacSubtreeCom(m, d, jc, 1)
        pos, vel = [], []
        for b in (1, 2, 3):
            jp, jr = np.zeros((3, 3)), np.zeros((3, 3))
            mujoco.mj_jac(m, d, jp, jr, d.xipos[b], b)
            pos.append(d.xipos[b][[0, 2]].copy())
            vel.append((jp @ qd)[[0, 2]])
        return dict(D=D, H=d.qfrc_bias.copy(), com=d.subtree_com[1][[0, 2]].copy(),
                    jc=jc[[0, 2]].copy(), pos=np.array(pos), vel=np.array(vel))

    def momenta(self, q: np.ndarray, qd: np.ndarray) -> tuple[float, float, float, float]:
        """(L_c, L about the ankle, and their natural scales sum m |r| |v|) about +y, from
        the body COM motion.
        About +y: L = sum m (z xd - x zd); each link's spin is -theta_dot about +y."""
        r = self.eval(q, qd)
        p, v = r["pos"], r["vel"]
        c = MASS @ p / MASS.sum()
        cd = MASS @ v / MASS.sum()
        rel, vr = p - c, v - cd
        spin = -INERTIA * float(np.sum(np.cumsum(qd)))
        lc = float(MASS @ (rel[:, 1] * vr[:, 0] - rel[:, 0] * vr[:, 1])) + spin
        la = float(MASS @ (p[:, 1] * v[:, 0] - p[:, 0] * v[:, 1])) + spin
        scale = float(MASS @ (np.linalg.norm(rel, axis=1) * np.linalg.norm(vr, axis=1)))
        scale_a = float(MASS @ (np.linalg.norm(p, axis=1) * np.linalg.norm(v, axis=1)))
        return lc, la, scale, scale_a


@pytest.fixture(scope="module")
def mjref() -> MjRef:
    return MjRef()


def rel_err(a, b, floor: float = 1e-12) -> float:
    a, b = np.atleast_1d(np.asarray(a, float)), np.atleast_1d(np.asarray(b, float))
    return float(np.max(np.abs(a - b)) / max(float(np.max(np.abs(b))), floor))


def richardson(f, h: float = 1e-3):
    """d/ds f(s) at s = 0, central differences with one Richardson step (O(h^4))."""
    d1 = (f(h) - f(-h)) / (2 * h)
    d2 = (f(h / 2) - f(-h / 2)) / h
    return (4 * d2 - d1) / 3


def random_states(n: int, seed: int):
    rng = np.random.default_rng(seed)
    q0 = core.stance(0.9)
    for _ in range(n):
        yield q0 + rng.uniform(-0.5, 0.5, 3), rng.uniform(-2.0, 2.0, 3)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_model_against_mujoco(prec: str, mjref: MjRef) -> None:
    tol = 1e-11 if prec == "double" else 2e-6
    for q, qd in random_states(40, seed=11):
        k = core.model_eval(q, qd, prec)
        r = mjref.eval(q, qd)
        errs = {
            "D": rel_err(k.D, r["D"]),
            "H": rel_err(k.H, r["H"]),
            "com": rel_err(k.com, r["com"]),
            "jc": rel_err(k.jc, r["jc"]),
            "comd": rel_err(k.comd, r["jc"] @ qd),
            "pc": rel_err(k.pc, r["pos"]),
            "th": rel_err(k.th, np.cumsum(q)),
        }
        bad = {n: e for n, e in errs.items() if not e <= tol}
        assert not bad, f"{prec} q={q.tolist()} qd={qd.tolist()}: {bad} > {tol}"
        np.testing.assert_allclose(k.D, k.D.T, rtol=0, atol=1e-12 if prec == "double" else 1e-5)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_model_rates_and_momentum(prec: str, mjref: MjRef) -> None:
    dbl = prec == "double"
    tol_fd = 1e-8 if dbl else 2e-6   # finite-difference references
    tol = 1e-11 if dbl else 2e-6
    tol_scale = 1e-12 if dbl else 5e-5  # of the natural scale (cancellation in L_c)
    eye = np.eye(3)
    for q, qd in random_states(25, seed=12):
        k = core.model_eval(q, qd, prec)
        jdot = richardson(lambda s: mjref.eval(q + s * qd, qd)["jc"]) @ qd
        assert rel_err(k.jcdqd, jdot) <= tol_fd, (prec, q, qd, k.jcdqd, jdot)
        lc, la, scale, scale_a = mjref.momenta(q, qd)
        assert abs(k.lc - lc) <= max(tol * abs(lc), tol_scale * scale), (prec, k.lc, lc)
        assert abs(k.l_ankle - la) <= max(tol * abs(la), tol_scale * scale_a), \
            (prec, k.l_ankle, la)
        # L = L_c + m (z xd - x zd): the ALIP relation of SPEC section 3.
        m = MASS.sum()
        alip_l = k.lc + m * (k.com[1] * k.comd[0] - k.com[0] * k.comd[1])
        assert abs(alip_l - la) <= max(tol * abs(la), tol_scale * scale_a), (prec, alip_l, la)
        # A_L: L_c is linear in qd, so column j is L_c at qd = e_j.
        def A_L(qq: np.ndarray) -> np.ndarray:
            return np.array([mjref.momenta(qq, eye[j])[0] for j in range(3)])
        assert rel_err(k.al, A_L(q)) <= tol, (prec, k.al, A_L(q))
        aldqd = float(richardson(lambda s: A_L(q + s * qd)) @ qd)
        al_scale = float(MASS @ np.sum((mjref.eval(q, qd)["pos"]) ** 2, axis=1)) \
            * float(np.max(np.abs(np.cumsum(qd)))) ** 2
        assert abs(k.aldqd - aldqd) <= max(tol_fd * abs(aldqd), tol_scale * al_scale), \
            (prec, q, qd, k.aldqd, aldqd)


def test_stance_is_nominal(mjref: MjRef) -> None:
    for prec, tol in (("double", 1e-9), ("float", 1e-5)):
        q = core.stance(0.9, prec)
        r = mjref.eval(q, np.zeros(3))
        assert abs(r["com"][0]) < tol and abs(r["com"][1] - 0.9) < tol, (prec, r["com"])
        assert abs(q.sum() - math.pi / 2) < tol and q[1] > 0, (prec, q)
        key = mujoco.mj_name2id(mjref.m, mujoco.mjtObj.mjOBJ_KEY, "nominal")
        np.testing.assert_allclose(q, mjref.m.key_qpos[key], atol=max(tol, 1e-9) * 10)


# ------------------------------------------------------------------ dense QP

def kkt_residuals(G, g, C, d, x, lam) -> dict:
    """Stationarity, primal and dual feasibility, complementarity of min 1/2 x'Gx + g'x
    s.t. Cx >= d with multipliers lam (>= 0)."""
    slack = C @ x - d if len(d) else np.zeros(0)
    return dict(
        stationarity=float(np.max(np.abs(G @ x + g - C.T @ lam))) if len(d) else
        float(np.max(np.abs(G @ x + g))),
        primal=float(max(0.0, -np.min(slack))) if len(d) else 0.0,
        dual=float(max(0.0, -np.min(lam))) if len(d) else 0.0,
        complementarity=float(np.max(np.abs(lam * slack))) if len(d) else 0.0,
    )


def ref_solutions(G, g, C, d) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(x quadprog, lam quadprog, x proxsuite)."""
    m = len(d)
    if m == 0:
        x = np.linalg.solve(G, -g)
        return x, np.zeros(0), x
    xq, _, _, _, lq, _ = quadprog.solve_qp(G, -g, C.T.copy(), d, 0)
    scale = max(1.0, float(np.max(np.abs(g))), float(np.max(np.abs(d))))
    res = proxqp.dense.solve(G, g, None, None, C, d, np.full(m, 1e20), eps_abs=1e-12 * scale,
                             eps_rel=0.0, max_iter=100000)
    assert res.info.status == proxqp.QPSolverOutput.PROXQP_SOLVED, res.info.status
    return xq, lq, res.x


def random_qp(rng: np.random.Generator, m: int):
    """Strictly convex, n = 3, feasible by construction (C x0 > d at a random x0)."""
    A = rng.normal(size=(3, 3))
    G = A @ A.T + 0.1 * np.eye(3)
    g = 3.0 * rng.normal(size=3)
    x0 = rng.normal(size=3)
    C = rng.normal(size=(m, 3))
    d = C @ x0 - (rng.exponential(0.5, size=m) + 1e-3)
    return G, g, C, d


def check_qp(G, g, C, d, prec: str, what: str) -> int:
    tol = 1e-6 if prec == "double" else 1e-3
    err, x, lam, it = core.qp_solve(G, g, C, d, precision=prec)
    assert err == 0, f"{what}: core QP returned {err} ({it} iterations)"
    xq, lq, xp = ref_solutions(G, g, C, d)
    scale = max(1.0, float(np.max(np.abs(xq))))
    assert np.max(np.abs(x - xq)) <= tol * scale, f"{what}: x {x} vs quadprog {xq}"
    assert np.max(np.abs(x - xp)) <= tol * scale, f"{what}: x {x} vs proxsuite {xp}"
    lscale = max(1.0, float(np.max(np.abs(lq)))) if len(d) else 1.0
    # float multipliers: the dual steps go through M^T M (squared conditioning) and
    # accumulate over the iterations; 5 % relative
    ltol = tol if prec == "double" else 5e-2
    if len(d):
        assert np.max(np.abs(lam - lq)) <= ltol * lscale, f"{what}: lam {lam} vs {lq}"
    # KKT at the core's own (x, lam), scaled by the problem's size.
    k = kkt_residuals(G, g, C, d, x, lam)
    gs = max(1.0, float(np.max(np.abs(G))) * scale + float(np.max(np.abs(g))))
    ds = max(1.0, float(np.max(np.abs(d)))) if len(d) else 1.0
    lim = dict(stationarity=ltol * gs, primal=tol * ds, dual=0.0,
               complementarity=tol * ds * lscale)
    bad = {n: v for n, v in k.items() if v > lim[n]}
    assert not bad, f"{what}: KKT residuals {bad} (limits {lim})"
    return int(np.count_nonzero(lam > 0))


@pytest.mark.parametrize("prec", PRECISIONS)
def test_qp_random_against_quadprog_proxsuite(prec: str) -> None:
    rng = np.random.default_rng(21)
    active = 0
    for i in range(150):
        m = int(rng.integers(0, 21))
        G, g, C, d = random_qp(rng, m)
        active += check_qp(G, g, C, d, prec, f"random QP {i} (m={m})")
    assert active > 50  # the problems do exercise the active set


def recorded_idqp_problems(n: int, seed: int):
    """ID-QPs at random states near the stance, with random references (the problem the
    ID-QP built and solved last, as exported by the shim)."""
    rng = np.random.default_rng(seed)
    q0 = core.stance(0.9)
    out = []
    for i in range(n):
        wide = i % 3 == 0
        q = q0 + rng.uniform(-0.3, 0.3, 3) * (1.0 if wide else 0.3)
        qd = rng.uniform(-1.5, 1.5, 3) * (1.0 if wide else 0.3)
        r = core.idqp(q, qd, h_ref=0.9 + rng.uniform(-0.08, 0.08),
                      th_ref=math.pi / 2 + rng.uniform(-0.15, 0.15),
                      lc_ref=rng.uniform(-0.4, 0.4), lc_rate=rng.uniform(-2, 2),
                      ua_ref=rng.uniform(-35, 35),
                      u_prev=np.array([0.0, -108.8, 0.0]) + rng.uniform(-40, 40, 3))
        out.append((q, qd, r))
    return out


def test_qp_recorded_idqp_against_quadprog_proxsuite() -> None:
    active = 0
    for i, (q, qd, r) in enumerate(recorded_idqp_problems(60, seed=22)):
        what = f"ID-QP {i} q={q.tolist()} qd={qd.tolist()} flags={r['flags']}"
        assert r["err"] == 0 and not r["flags"] & 4, what
        active += check_qp(r["G"], r["g"], r["C"], r["d"], "double", what)
        # the ID-QP's own answer is that solution, and its torques are D qdd + H
        xq, _, _ = ref_solutions(r["G"], r["g"], r["C"], r["d"])
        np.testing.assert_allclose(r["qdd"], xq, atol=1e-6 * max(1.0, np.abs(xq).max()))
        k = core.model_eval(q, qd)
        np.testing.assert_allclose(r["tau"], k.D @ r["qdd"] + k.H, atol=1e-6)
        assert np.all(np.abs(r["tau"]) <= 250.0 + 1e-9), what
    assert active > 10


def test_qp_recorded_idqp_float() -> None:
    """The float core on the ID-QP's problems (built by the double library). Regression:
    a primal-step test not invariant to the scale of G made feasible ID-QPs return
    BC_ERR_INFEASIBLE in float, and normal-equation dual steps left 2 % errors."""
    bad = []
    probs = recorded_idqp_problems(30, seed=23)
    for i, (q, qd, r) in enumerate(probs):
        G, g, C, d = r["G"], r["g"], r["C"], r["d"]
        err, x, lam, it = core.qp_solve(G, g, C, d, precision="float")
        xq, _, _ = ref_solutions(G, g, C, d)
        dx = float(np.max(np.abs(x - xq)))
        if err != 0 or dx > 1e-3 * max(1.0, float(np.max(np.abs(xq)))):
            bad.append(f"#{i} q={np.round(q, 6).tolist()} qd={np.round(qd, 6).tolist()}: "
                       f"err {err}, |x - x*| {dx:.3g}, min slack {float(np.min(C @ x - d)):.3g}")
    assert not bad, f"{len(bad)} of {len(probs)} float QPs wrong:\n" + "\n".join(bad)


# ------------------------------------------------------------------ MPC vs IPOPT

MPC_CASES = [(P, form) for P in (10, 20) for form in ("dcm", "seed")]


@pytest.fixture(scope="module")
def ipopt_solvers() -> dict:
    return {(P, form): im.IpoptMPC(mp.MPCParams(P=P, capture=form)) for P, form in MPC_CASES}


def capturable_states(p: mp.MPCParams, n: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """s0 capturable in the DCM sense (|m z w x + L| < 0.6 zeta) and inside this form's
    capture barrier; v_prev within 30 % of the bounds."""
    dcm = mp.MPCParams(P=p.P)
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < n:
        s0 = mp.sample_capturable_state(dcm, rng, frac=0.6)
        if abs(float(p.c @ s0)) < 0.6 * p.zeta:
            out.append((s0, rng.uniform(-0.3, 0.3, 2) * p.vmax))
    return out


@pytest.mark.parametrize("P,form", MPC_CASES)
def test_mpc_optimum_against_ipopt(P: int, form: str, ipopt_solvers: dict) -> None:
    """Double: cost to 1e-8 relative; V to 1e-5, or within the distance to the optimum
    that the core's own FOOC break (||grad|| < 1e-6) allows, which is ||H^-1 grad||: one
    Newton step from the core's V must then land on IPOPT's V to 1e-7."""
    p = mp.MPCParams(P=P, capture=form)
    ip = ipopt_solvers[(P, form)]
    c = core.Mpc(horizon=P, cp_form=form, precision="double")
    np.testing.assert_allclose(c.vmax, p.vmax, rtol=1e-12)
    np.testing.assert_allclose(c.c, p.c, rtol=1e-12)
    np.testing.assert_allclose(c.Ad, p.A_d, rtol=1e-12)
    np.testing.assert_allclose(c.Bd, p.B_d, rtol=1e-12, atol=1e-15)
    for i, (s0, vp) in enumerate(capturable_states(p, 10, seed=31 + P)):
        what = f"P={P} {form} s0={s0.tolist()} v_prev={vp.tolist()}"
        V, info = c.solve(s0, vp, max_iter=100)
        Vi, fi, st = ip.solve(s0, vp)
        assert st.success, f"{what}: IPOPT {st.return_status}"
        assert info["code"] in (0, 1, 2) and not info["flags"] & 1, f"{what}: core {info}"
        f = mp.cost(p, V, s0, vp)
        assert math.isfinite(f) and abs(f - fi) <= 1e-8 * abs(fi), f"{what}: f {f} vs {fi}"
        assert abs(info["cost"] - f) <= 1e-10 * abs(f), f"{what}: reported {info['cost']}"
        # the core's own cost function at IPOPT's optimum, too
        assert abs(c.cost(s0, vp, Vi) - fi) <= 1e-10 * abs(fi), what
        gr = mp.gradient(p, V, s0, vp)
        step = np.linalg.solve(mp.hessian(p, V, s0, vp), gr)
        dV = float(np.max(np.abs(V - Vi)))
        assert dV <= max(1e-5, 3.0 * float(np.max(np.abs(step)))), \
            f"{what}: |V - V_ipopt| = {dV:.2e}, Newton step {np.max(np.abs(step)):.2e}"
        assert np.max(np.abs(V - step - Vi)) <= 1e-7, f"{what}: Newton-refined V off"


@pytest.mark.parametrize("P,form", MPC_CASES)
def test_mpc_float_cost_against_ipopt(P: int, form: str, ipopt_solvers: dict) -> None:
    p = mp.MPCParams(P=P, capture=form)
    c = core.Mpc(horizon=P, cp_form=form, precision="float")
    for s0, vp in capturable_states(p, 6, seed=41 + P):
        V, info = c.solve(s0, vp, max_iter=100)
        Vi, fi, st = ipopt_solvers[(P, form)].solve(s0, vp)
        assert st.success
        f = mp.cost(p, V, s0, vp)  # double evaluation of the float optimum
        assert info["code"] in (0, 1, 2) and not info["flags"] & 1, info
        assert math.isfinite(f) and 0.0 <= (f - fi) <= 1e-4 * fi + 1e-9, (s0, vp, f, fi)


# ------------------------------------------------------------------ closed loop

@pytest.mark.parametrize("prec", PRECISIONS)
def test_closed_loop_balances_5s(prec: str) -> None:
    m = mujoco.MjModel.from_xml_path(str(MODEL))
    d = mujoco.MjData(m)
    rng = np.random.default_rng(51)
    ctrl = core.Controller(prec)
    d.qpos[:] = core.stance(0.9) + rng.uniform(-0.05, 0.05, 3)
    d.qvel[:] = rng.uniform(-0.05, 0.05, 3)
    mujoco.mj_forward(m, d)
    tau_max = 0.0
    for k in range(5000):  # 1 kHz for 5 s; MuJoCo's timestep is 1 ms
        o = ctrl.unpack(ctrl.step(k + 1, k * 1000, d.qpos.copy(), d.qvel.copy()))
        assert np.all(np.isfinite(o["tau"])), (k, o)
        tau_max = max(tau_max, float(np.max(np.abs(o["tau"]))))
        if k > 0:
            assert o["mode"] == 2 and o["faults"] == 0, (k, o["mode"], o["faults"])
        d.ctrl[:] = o["tau"]
        mujoco.mj_step(m, d)
    mujoco.mj_forward(m, d)
    com = d.subtree_com[1]
    torso = float(np.sum(d.qpos))
    o = ctrl.unpack(ctrl.step(5001, 5000 * 1000, d.qpos.copy(), d.qvel.copy()))
    assert o["mode"] == 2 and o["faults"] == 0, o
    assert abs(com[0]) < 5e-3, f"{prec}: x_c = {com[0]}"
    assert abs(com[2] - 0.9) < 5e-3, f"{prec}: h = {com[2]}"
    assert abs(torso - math.pi / 2) < 0.01, f"{prec}: torso = {torso}"
    assert tau_max <= 250.0, tau_max
