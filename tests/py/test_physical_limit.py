"""TPM CasADi dynamics and the physical push limit (SPEC sections 2 and 9)."""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools"))

ca = pytest.importorskip("casadi")

import physical_limit as pl  # noqa: E402
from tpm_casadi import TpmParams, build_model, impulse_velocity, nominal_stance  # noqa: E402

MODEL_XML = ROOT / "models" / "tpm.xml"


@pytest.fixture(scope="module")
def mdl():
    return build_model()


def random_states(n: int, seed: int = 1):
    rng = np.random.default_rng(seed)
    p = TpmParams()
    lo, hi = np.array(p.q_min), np.array(p.q_max)
    for _ in range(n):
        yield rng.uniform(lo, hi), rng.uniform(-3.0, 3.0, 3)


def test_nominal_stance(mdl):
    q = nominal_stance()
    c = np.array(mdl.com(q)).ravel()
    assert abs(c[0]) < 1e-12 and abs(c[1] - 0.9) < 1e-12
    assert abs(q.sum() - math.pi / 2) < 1e-12  # torso vertical
    assert 0 < q[0] < math.pi / 2 and q[1] > 0  # knee ahead of the ankle
    np.testing.assert_allclose(q, [0.9381, 1.3837, -0.7509], atol=1e-4)
    # Static holding torques: the COM is over the ankle, so no ankle torque.
    assert abs(float(mdl.G(q)[0])) < 1e-9


def test_mass_matrix_symmetric_pd(mdl):
    for q, _ in random_states(50):
        D = np.array(mdl.D(q))
        np.testing.assert_allclose(D, D.T, atol=1e-12)
        assert np.linalg.eigvalsh(D).min() > 0


def test_lagrangian_by_finite_differences(mdl):
    """D and H against central differences of the kinetic and potential energy."""
    eps = 1e-6
    for q, qd in random_states(10, seed=2):
        T = lambda qq, vv: float(mdl.energy(qq, vv)[0])  # noqa: E731
        Vp = lambda qq: float(mdl.energy(qq, np.zeros(3))[1])  # noqa: E731
        D = np.array(mdl.D(q))
        np.testing.assert_allclose(2 * T(q, qd), qd @ D @ qd, rtol=1e-10)
        # H = d/dt(D) qd - dT/dq + dV/dq, with d/dt(D) qd by differentiating D qd along qd.
        dDqd = (np.array(mdl.D(q + eps * qd)) - np.array(mdl.D(q - eps * qd))) @ qd / (2 * eps)
        dTdq = np.array([(T(q + eps * e, qd) - T(q - eps * e, qd)) / (2 * eps)
                         for e in np.eye(3)])
        dVdq = np.array([(Vp(q + eps * e) - Vp(q - eps * e)) / (2 * eps) for e in np.eye(3)])
        H = np.array(mdl.H(q, qd)).ravel()
        np.testing.assert_allclose(H, dDqd - dTdq + dVdq, atol=1e-6)


def test_energy_conservation_unforced(mdl):
    """Integrate the unforced dynamics for 1 s and check that T + V is conserved.

    Started near the hanging equilibrium: with point masses and 1e-6 link inertias the
    chain whips (tens of rad/s), so an adaptive high-order integrator is used; a
    non-conservative error in H would show as drift far above its 1e-10 tolerance.
    """
    from scipy.integrate import solve_ivp

    zero = np.zeros(3)

    def rhs(_t, x):
        return np.concatenate([x[3:], np.array(mdl.fdyn(x[:3], x[3:], zero)).ravel()])

    for q0, v0 in [([-math.pi / 2 + 0.4, -0.5, 0.6], [1.0, -1.0, 2.0]),
                   (nominal_stance() + [0.02, -0.02, 0.03], [0.1, -0.1, 0.2])]:
        x0 = np.concatenate([q0, v0])
        sol = solve_ivp(rhs, (0.0, 1.0), x0, method="DOP853", rtol=1e-11, atol=1e-11)
        assert sol.success
        E = [float(np.sum(mdl.energy(x[:3], x[3:]))) for x in sol.y.T]
        drift = max(abs(e - E[0]) for e in E)
        assert drift < 1e-6 * max(1.0, abs(E[0])), (E[0], drift)


def test_grf_and_impulse_consistent(mdl):
    """f = m (c_dd + g z) by finite differences of the COM; impulse gives torso dv = J."""
    p = mdl.p
    eps = 1e-6
    for q, qd in random_states(5, seed=3):
        a = np.array([1.0, -2.0, 3.0])
        c = lambda s: np.array(  # noqa: E731
            mdl.com(q + s * qd + 0.5 * s * s * a)).ravel()
        cdd = (c(eps) - 2 * c(0.0) + c(-eps)) / eps ** 2
        f = np.array(mdl.grf(q, qd, a)).ravel()
        np.testing.assert_allclose(f, p.m_total * (cdd + [0, p.g]), rtol=1e-3, atol=1e-2)
    qn = nominal_stance()
    dv = impulse_velocity(mdl, qn, 10.0)
    # Momentum balance of the impulse: the generalised momentum change is Jt^T [J, 0].
    np.testing.assert_allclose(np.array(mdl.D(qn)) @ dv,
                               np.array(mdl.Jtorso(qn)).T @ [10.0, 0.0], atol=1e-9)


def test_against_mujoco(mdl):
    if not MODEL_XML.exists():
        pytest.skip(f"{MODEL_XML.relative_to(ROOT)} does not exist: no MuJoCo cross-check")
    try:
        import mujoco
    except ImportError:
        pytest.skip("python package mujoco not installed: no MuJoCo cross-check")
    m = mujoco.MjModel.from_xml_path(str(MODEL_XML))
    d = mujoco.MjData(m)
    for q, qd in random_states(20, seed=4):
        d.qpos[:] = q
        d.qvel[:] = qd
        mujoco.mj_forward(m, d)
        M = np.zeros((m.nv, m.nv))
        mujoco.mj_fullM(m, M, d.qM)
        np.testing.assert_allclose(np.array(mdl.D(q)), M, rtol=1e-9, atol=1e-9)
        np.testing.assert_allclose(np.array(mdl.H(q, qd)).ravel(), d.qfrc_bias,
                                   rtol=1e-9, atol=1e-8)
        tid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "torso_com")
        xt = d.site_xpos[tid]
        ct = np.array(mdl.com_torso(q)).ravel()
        np.testing.assert_allclose([xt[0], xt[2]], ct, atol=1e-12)


def test_ankle_strategy_bound():
    p = TpmParams()
    h_push = float(build_model(p).com_torso(nominal_stance(p))[1])
    assert abs(h_push - 1.068737) < 1e-5
    expect = 40 * 0.9 * math.sqrt(9.81 / 0.9) * 0.1 / h_push
    assert abs(pl.ankle_strategy_bound(p) - expect) < 1e-12
    assert abs(expect - 11.121) < 1e-3


@pytest.fixture(scope="module", params=[1, -1], ids=["pos", "neg"])
def coarse_solution(request):
    cfg = pl.LimitConfig(n_intervals=40)
    res, chk = pl.solve_limit(request.param, cfg)
    return cfg, res, chk


def test_coarse_limit(coarse_solution):
    cfg, res, chk = coarse_solution
    J_ank = pl.ankle_strategy_bound()
    print(f"direction {res.direction:+d}: J = {res.impulse_ns:.3f} N s, {res.status}, "
          f"{res.iterations} iterations, {res.solve_time_s:.1f} s")
    assert res.converged, res.status
    assert 0.5 * J_ank < res.impulse_ns < 100.0


def test_stored_limit_matches_tool(coarse_solution):
    """tests/vectors/physical_limit.json (the N = 200 run the push criteria test uses) is
    this tool's figure: the limit grows by ~0.3 % per refinement (docs/physical_limit.md),
    so the N = 40 solve lies below it (measured 1.4 % +x, 2.9 % -x), by at most 5 %."""
    _, res, _ = coarse_solution
    ref = json.loads((Path(__file__).resolve().parents[1] / "vectors"
                      / "physical_limit.json").read_text())
    assert ref["N"] == 200 and ref["converged"]
    stored = abs(ref["limit_pos_ns" if res.direction > 0 else "limit_neg_ns"])
    assert res.impulse_ns <= stored * 1.001, (res.impulse_ns, stored)
    assert res.impulse_ns >= stored * 0.95, (res.impulse_ns, stored)


def test_coarse_trajectory_feasible(coarse_solution):
    """Independent numpy re-check at the collocation points (nodes and midpoints)."""
    cfg, res, chk = coarse_solution
    assert cfg.n_sub == 2
    tol = 1e-5  # N, N m, m, rad: IPOPT's constraint tolerance is 1e-8
    assert chk.max_violation_nodes < tol
    assert chk.max_violation_sub < tol
    assert chk.max_defect < 1e-8
    assert chk.initial_error < 1e-8 and chk.terminal_error < 1e-8
    assert chk.joint_limit_violation < 1e-6
    assert np.all(chk.tau_peak <= 250.0 + tol)
    assert chk.fz_min >= -tol and chk.min_height >= -tol
    p = TpmParams()
    assert np.all(res.q >= np.array(p.q_min) - 1e-6)
    assert np.all(res.q <= np.array(p.q_max) + 1e-6)


def test_coarse_torques_by_mujoco(coarse_solution):
    """Node torques and CoP of the optimal trajectory re-derived with MuJoCo alone:
    tau by inverse dynamics, f_z = m (Jc a + Jcdot v + g)_z with MuJoCo's subtree-COM
    Jacobian (Jcdot v by a central difference along v)."""
    if not MODEL_XML.exists():
        pytest.skip(f"{MODEL_XML.relative_to(ROOT)} does not exist: no MuJoCo re-check")
    try:
        import mujoco
    except ImportError:
        pytest.skip("python package mujoco not installed: no MuJoCo re-check")
    _cfg, res, _chk = coarse_solution
    m = mujoco.MjModel.from_xml_path(str(MODEL_XML))
    # The optimum rides on joint limits; MuJoCo's soft limit forces would enter qfrc_inverse.
    m.opt.disableflags |= mujoco.mjtDisableBit.mjDSBL_LIMIT
    d = mujoco.MjData(m)
    p = TpmParams()
    body = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, "shank")  # subtree = robot

    def jac_com(q):
        d.qpos[:] = q
        mujoco.mj_forward(m, d)
        jc = np.zeros((3, m.nv))
        mujoco.mj_jacSubtreeCom(m, d, jc, body)
        return jc

    eps = 1e-6
    for q, v, a in zip(res.q, res.qd, res.qdd):
        jdv = (jac_com(q + eps * v) - jac_com(q - eps * v)) @ v / (2 * eps)
        fz = p.m_total * ((jac_com(q) @ a)[2] + jdv[2] + p.g)
        d.qpos[:], d.qvel[:], d.qacc[:] = q, v, a
        mujoco.mj_inverse(m, d)
        tau = d.qfrc_inverse.copy()
        assert np.all(np.abs(tau) <= p.tau_max + 1e-4), tau
        assert fz >= -1e-3 and abs(tau[0]) <= p.d_max * fz + 1e-3, (tau, fz)
