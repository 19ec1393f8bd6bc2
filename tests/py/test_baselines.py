"""The reference MPC problem and its peers (seed baseline, CasADi + IPOPT) agree.

docs/mpc_cost.md is the definition; these tests check that mpc_problem implements it, that
the seed baseline and IPOPT minimise the same function, and that the seed's break codes
are reachable.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import scipy.linalg

from sim_bridge.baselines import ipopt_mpc as im
from sim_bridge.baselines import mpc_problem as mp
from sim_bridge.baselines import seed_mpc as sm

# Newton with the seed's backtracking on the Hessian-step: converges from the LQR start.
CONVERGING = sm.SeedSettings(nno_line_search=True, max_iter=100)


def direct_cost(p: mp.MPCParams, V: np.ndarray, s0: np.ndarray, v_prev: np.ndarray) -> float:
    """docs/mpc_cost.md transcribed term by term (independent of mpc_problem.cost)."""
    Vm = V.reshape(p.P, 2)
    S = [np.asarray(s0, dtype=float)]
    for k in range(p.P):
        S.append(p.A_d @ S[-1] + p.B_d @ Vm[k])
    S = np.array(S[1:])
    Ws, Wd = np.diag(p.W_s), np.diag(p.W_delta)
    e = S - np.asarray(p.s_ref)
    f = sum(e[k] @ Ws @ e[k] for k in range(p.P))
    dV = Vm - np.vstack([v_prev, Vm[:-1]])
    f += sum(dV[k] @ Wd @ dV[k] for k in range(p.P))
    vm2 = p.vmax**2
    f += p.w_v2 * np.sum(np.log(vm2) - np.log(vm2 - Vm**2))
    y = S @ p.c
    f += p.w_cp * np.sum(np.log(p.zeta**2) - np.log(p.zeta**2 - y**2))
    return float(f)


def states(p: mp.MPCParams, n: int, seed: int) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    return [mp.sample_capturable_state(p, rng) for _ in range(n)]


# ---------------------------------------------------------------- model and cost


@pytest.mark.parametrize("dt", [0.05, 0.01])
def test_zoh_matches_expm(dt: float) -> None:
    p = mp.MPCParams(dt=dt)
    M = np.zeros((4, 4))
    M[:2, :2], M[:2, 2:] = p.A, p.B
    E = scipy.linalg.expm(M * dt)  # [[expm(A dt), int expm(A t) dt B], [0, I]]
    np.testing.assert_allclose(p.A_d, scipy.linalg.expm(p.A * dt), rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose(p.B_d, E[:2, 2:], rtol=1e-12, atol=1e-14)


def test_euler_is_the_seed_modified_euler_step() -> None:
    p = sm.seed_params()
    rng = np.random.default_rng(0)
    for _ in range(10):
        s, v = rng.normal(size=2) * [0.05, 5.0], rng.normal(size=2) * 5.0
        ref = sm.modified_euler_step(p.A, p.B, s, v, p.dt)
        np.testing.assert_allclose(p.A_d @ s + p.B_d @ v, ref, rtol=1e-13, atol=1e-15)
    # and it differs from the exact ZOH (so the option is not a no-op)
    assert not np.allclose(p.A_d, mp.MPCParams().A_d, rtol=1e-6, atol=0)


def test_derived_constants() -> None:
    p = mp.MPCParams()
    w = math.sqrt(9.81 / 0.9)
    assert p.zeta == pytest.approx(40 * 0.9 * w * 0.1, rel=1e-15)
    np.testing.assert_allclose(p.vmax, [0.4, 40 * 9.81 * 0.1], rtol=1e-15)
    np.testing.assert_allclose(mp.MPCParams(lc_max=0).vmax[0], p.zeta, rtol=1e-15)
    np.testing.assert_allclose(p.c, [40 * 0.9 * w, 1.0], rtol=1e-15)
    np.testing.assert_allclose(mp.MPCParams(capture="seed").c, [0.0, 1.0])
    with pytest.raises(ValueError):
        mp.MPCParams(capture="zmp")
    with pytest.raises(ValueError):
        mp.MPCParams(discretisation="rk4")


@pytest.mark.parametrize("P", [5, 10, 20])
@pytest.mark.parametrize("disc", ["zoh", "euler"])
@pytest.mark.parametrize("cap", ["dcm", "seed"])
def test_cost_matches_the_definition(P: int, disc: str, cap: str) -> None:
    p = mp.MPCParams(P=P, discretisation=disc, capture=cap)
    rng = np.random.default_rng(P)
    s0 = np.array([0.01, 1.0])
    for _ in range(5):
        vp = rng.uniform(-0.3, 0.3, 2) * p.vmax
        V = np.clip(mp.lqr_rollout_guess(p, s0) + rng.normal(size=2 * P) * 0.05 * np.tile(p.vmax, P),
                    -0.97 * np.tile(p.vmax, P), 0.97 * np.tile(p.vmax, P))
        f = mp.cost(p, V, s0, vp)
        assert np.isfinite(f)
        assert f == pytest.approx(direct_cost(p, V, s0, vp), rel=1e-12)
    # f = 0 only at the reference with zero inputs
    assert mp.cost(p, np.zeros(2 * P), np.zeros(2), np.zeros(2)) == 0.0
    assert mp.cost(p, np.zeros(2 * P), np.zeros(2), np.array([0.1, 0.0])) > 0.0


def test_cost_is_inf_outside_the_barriers() -> None:
    p = mp.MPCParams(P=10)
    s0, vp = np.zeros(2), np.zeros(2)
    V = np.zeros(2 * p.P)
    for i in (0, 1):  # an input at or beyond its bound, anywhere in the horizon
        for k in (0, p.P - 1):
            for scale in (1.0, 1.5):
                W = V.copy()
                W[2 * k + i] = -scale * p.vmax[i]
                assert mp.cost(p, W, s0, vp) == math.inf
            W = V.copy()
            W[2 * k + i] = 0.999 * p.vmax[i]
            assert np.isfinite(mp.cost(p, W, s0, vp))
    # a state whose capture output leaves +-zeta under zero input (the ALIP diverges)
    s_edge = np.array([0.0, 0.95 * p.zeta])
    assert abs(p.c @ s_edge) < p.zeta
    assert mp.cost(p, V, s_edge, vp) == math.inf
    assert np.isfinite(mp.cost(p, mp.lqr_rollout_guess(p, s_edge), s_edge, vp))
    # beyond the limit at k = 1
    s_out = np.array([0.0, 1.2 * p.zeta])
    assert mp.cost(p, mp.lqr_rollout_guess(p, s_out), s_out, vp) == math.inf
    W = V.copy()
    W[3] = np.nan
    assert mp.cost(p, W, s0, vp) == math.inf
    assert not mp.in_domain(p, V, s_edge)


@pytest.mark.parametrize("P", [5, 10, 20])
@pytest.mark.parametrize("disc", ["zoh", "euler"])
def test_analytic_gradient_and_hessian_match_central_differences(P: int, disc: str) -> None:
    p = mp.MPCParams(P=P, discretisation=disc)
    rng = np.random.default_rng(100 + P)
    for s0 in states(p, 3, seed=P):
        vp = rng.uniform(-0.3, 0.3, 2) * p.vmax
        V = np.clip(mp.lqr_rollout_guess(p, s0) + rng.normal(size=2 * P) * 0.05 * np.tile(p.vmax, P),
                    -0.97 * np.tile(p.vmax, P), 0.97 * np.tile(p.vmax, P))
        assert mp.in_domain(p, V, s0)
        g = mp.gradient(p, V, s0, vp)
        h = 1e-5
        E = np.eye(2 * P)
        gn = np.array(
            [(mp.cost(p, V + h * e, s0, vp) - mp.cost(p, V - h * e, s0, vp)) / (2 * h) for e in E]
        )
        np.testing.assert_allclose(g, gn, rtol=1e-6, atol=1e-6 * (1 + np.abs(g).max()))
        H = mp.hessian(p, V, s0, vp)
        Hn = np.array(
            [(mp.gradient(p, V + h * e, s0, vp) - mp.gradient(p, V - h * e, s0, vp)) / (2 * h)
             for e in E]
        )
        np.testing.assert_allclose(H, Hn, rtol=1e-6, atol=1e-7 * np.abs(H).max())
        np.testing.assert_allclose(H, H.T, rtol=0, atol=1e-12 * np.abs(H).max())
        # the seed's cost-only central-difference Hessian approximates it too
        f = sm._Counted(p, s0, vp)
        Hs = sm.fd_hessian(f, V, f(V), 1e-4)
        np.testing.assert_allclose(Hs, H, rtol=0, atol=1e-4 * np.abs(H).max())


def test_gradient_check_can_fail() -> None:
    """Negative control: a wrong weight in the gradient is caught by the comparison."""
    p = mp.MPCParams(P=5)
    q = mp.MPCParams(P=5, W_s=(2500.0, 11.0))
    s0, vp = np.array([0.02, 2.0]), np.zeros(2)
    V = mp.lqr_rollout_guess(p, s0)
    assert not np.allclose(mp.gradient(p, V, s0, vp), mp.gradient(q, V, s0, vp), rtol=1e-6)


def test_lqr_rollout_start_is_feasible_for_capturable_states() -> None:
    for disc in ("zoh", "euler"):
        p = mp.MPCParams(discretisation=disc)
        for s0 in states(p, 200, seed=7):
            assert abs(p.c @ s0) < 0.8 * p.zeta
            V = mp.lqr_rollout_guess(p, s0)
            assert np.all(np.abs(V.reshape(-1, 2)) <= 0.95 * p.vmax + 1e-12)
            assert np.isfinite(mp.cost(p, V, s0, np.zeros(2)))
    # while V = 0 is not, for most of them (SPEC section 4)
    p = mp.MPCParams()
    n_inf = sum(not np.isfinite(mp.cost(p, np.zeros(2 * p.P), s0, np.zeros(2)))
                for s0 in states(p, 50, seed=8))
    assert n_inf > 25


# ---------------------------------------------------------------- seed baseline vs IPOPT


@pytest.fixture(scope="module")
def ipopt_solvers() -> dict[tuple[int, str], im.IpoptMPC]:
    return {}


def _ipopt(cache: dict, P: int, disc: str) -> tuple[mp.MPCParams, im.IpoptMPC]:
    p = mp.MPCParams(P=P, discretisation=disc)
    if (P, disc) not in cache:
        cache[(P, disc)] = im.IpoptMPC(p)
    return p, cache[(P, disc)]


@pytest.mark.parametrize(
    "P,disc,n", [(5, "euler", 3), (10, "euler", 3), (20, "euler", 2), (10, "zoh", 2)]
)
def test_seed_nno_and_ipopt_find_the_same_optimum(
    ipopt_solvers: dict, P: int, disc: str, n: int
) -> None:
    p, solver = _ipopt(ipopt_solvers, P, disc)
    rng = np.random.default_rng(1000 + P)
    for s0 in states(p, n, seed=11 * P + len(disc)):
        vp = rng.uniform(-0.3, 0.3, 2) * p.vmax
        V_ip, f_ip, st = solver.solve(s0, vp)
        assert st.success, st.return_status
        assert st.grad_norm < 1e-8
        r = sm.solve(p, s0, vp, settings=CONVERGING)
        assert r.code == sm.CODE_FOOC, r
        assert r.grad_norm < CONVERGING.eps_grad
        np.testing.assert_allclose(r.V, V_ip, rtol=0, atol=1e-5)
        assert r.cost == pytest.approx(f_ip, rel=1e-10)
        assert f_ip == pytest.approx(mp.cost(p, V_ip, s0, vp), rel=1e-14)
        # analytic optimality at the common optimum
        assert np.linalg.norm(mp.gradient(p, r.V, s0, vp)) < 1e-5


def test_different_problems_give_different_optima(ipopt_solvers: dict) -> None:
    """Negative control: the agreement tolerance separates a slightly different cost."""
    p, solver = _ipopt(ipopt_solvers, 10, "euler")
    s0, vp = np.array([0.03, -3.0]), np.zeros(2)
    V_ip, _, _ = solver.solve(s0, vp)
    q = mp.MPCParams(P=10, discretisation="euler", w_cp=110.0)
    r = sm.solve(q, s0, vp, settings=CONVERGING)
    assert r.code == sm.CODE_FOOC
    assert np.abs(r.V - V_ip).max() > 1e-3


def test_ipopt_solver_is_reused_and_deterministic(ipopt_solvers: dict) -> None:
    p, solver = _ipopt(ipopt_solvers, 10, "zoh")
    s0, vp = np.array([-0.02, 4.0]), np.array([1.0, -2.0])
    V1, f1, st1 = solver.solve(s0, vp)
    V2, f2, _ = solver.solve(s0, vp, V0=V1)  # warm start at the optimum
    np.testing.assert_allclose(V2, V1, rtol=0, atol=1e-9)
    assert f2 == pytest.approx(f1, rel=1e-13)
    assert st1.wall_s > 0.0
    Vb, fb, stb = im.IpoptMPC(p, im.IpoptSettings(bounds=True)).solve(s0, vp)
    assert stb.success
    np.testing.assert_allclose(Vb, V1, rtol=0, atol=1e-6)


# ---------------------------------------------------------------- break codes


def test_break_code_0_zero_cost() -> None:
    for method in ("nno", "ngd"):
        p = sm.seed_params(P=10)
        r = sm.solve(p, np.zeros(2), np.zeros(2), V0=np.zeros(20), method=method)
        assert r.code == sm.CODE_ZERO_COST
        assert r.iterations == 0 and r.cost == 0.0
        np.testing.assert_array_equal(r.V, np.zeros(20))


def test_break_code_1_fooc() -> None:
    p = sm.seed_params(P=10)
    s0 = np.array([0.02, -1.0])
    r = sm.solve(p, s0, np.zeros(2))  # literal algorithm 2 (full Hessian-step)
    assert r.code == sm.CODE_FOOC, r
    assert 1 <= r.iterations <= 10
    assert r.grad_norm < sm.SeedSettings().eps_grad
    assert np.linalg.norm(mp.gradient(p, r.V, s0, np.zeros(2))) < 1e-5


def test_break_code_minus_1_iteration_cap() -> None:
    p = sm.seed_params(P=10)
    s0 = states(p, 1, seed=3)[0]
    for method, cap in (("nno", 1), ("ngd", 5)):
        st = sm.SeedSettings(nno_line_search=True, max_iter=cap)
        r = sm.solve(p, s0, np.zeros(2), method=method, settings=st)
        assert r.code == sm.CODE_ITER_CAP, r
        assert r.iterations == cap
        assert r.grad_norm > st.eps_grad
        assert r.cost < mp.cost(p, mp.lqr_rollout_guess(p, s0), s0, np.zeros(2))


def test_break_code_minus_2_divergence() -> None:
    p = sm.seed_params(P=10)
    s_edge = np.array([0.0, 0.95 * p.zeta])
    for method in ("nno", "ngd"):  # V = 0 leaves the capture barrier: f = inf at the start
        r = sm.solve(p, s_edge, np.zeros(2), V0=np.zeros(20), method=method)
        assert r.code == sm.CODE_DIVERGED
        assert r.iterations == 0
        assert math.isnan(r.grad_norm)


def test_full_hessian_step_can_leave_the_barrier() -> None:
    """The literal algorithm 2 diverges from some LQR starts; the backtracking one does not."""
    p = sm.seed_params(P=10)
    codes_full, codes_ls = [], []
    for s0 in states(p, 6, seed=2):
        codes_full.append(sm.solve(p, s0, np.zeros(2)).code)
        codes_ls.append(sm.solve(p, s0, np.zeros(2), settings=CONVERGING).code)
    assert sm.CODE_DIVERGED in codes_full
    assert all(c == sm.CODE_FOOC for c in codes_ls)


def test_break_code_2_zero_change() -> None:
    p = sm.seed_params(P=5)
    s0 = np.array([0.01, 0.5])
    r = sm.solve(p, s0, np.zeros(2), settings=sm.SeedSettings(eps_step=1e6, eps_grad=1e-12))
    assert r.code == sm.CODE_ZERO_CHANGE
    assert r.iterations == 1


def test_ngd_descends_with_backtracking() -> None:
    p = sm.seed_params(P=5)
    s0 = np.array([0.03, 2.0])
    r = sm.solve(p, s0, np.zeros(2), method="ngd", settings=sm.SeedSettings(max_iter=50))
    f0 = mp.cost(p, mp.lqr_rollout_guess(p, s0), s0, np.zeros(2))
    assert np.all(np.diff([f0] + r.history) <= 0.0)
    assert r.cost < f0
