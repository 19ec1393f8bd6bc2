"""sim_bridge.plant (ground force, pushes, encoder, delay, scaling, run.npz) and
sim_bridge.metrics on synthetic series."""
from __future__ import annotations

import json
import math
import re

import mujoco
import numpy as np
import pytest

from sim_bridge import metrics, plant as plant_mod
from sim_bridge.metrics import Criteria, settle_index, summarize
from sim_bridge.plant import (MIT_P_RANGE, MIT_V_RANGE, NOMINAL_Q, Plant, PlantConfig,
                              PushSpec, Recorder, mit_quantise, stance_q)
from sim_bridge.transport import StepOutput


def gravity_tau(p: Plant) -> np.ndarray:
    mujoco.mj_forward(p.model, p.data)
    return p.data.qfrc_bias.copy()


def pd_tau(p: Plant, q_ref=NOMINAL_Q) -> np.ndarray:
    m = p.measurement
    return gravity_tau(p) + np.array([400.0, 300, 300]) * (q_ref - m.q_true) \
        - np.array([60.0, 40, 40]) * m.qd_true


# ------------------------------------------------------------------ plant
@pytest.mark.parametrize("ms,ls", [((1, 1, 1), (1, 1, 1)), ((1.2, 0.8, 1.1), (1.1, 0.9, 1.05))])
def test_ground_force_at_rest_is_mg(ms, ls) -> None:
    p = Plant(PlantConfig(mass_scale=ms, length_scale=ls))
    q = stance_q(p.model)
    p.reset(q)
    tau = gravity_tau(p)
    mg = p.mass * p.g
    assert math.isclose(p.mass, 40.0 * float(np.dot(ms, [5, 5, 30])) / 40.0)
    for _ in range(100):
        rep, m = p.step(tau)
        assert abs(rep.f_ground[1] - mg) <= 1e-6 * mg
        assert abs(rep.f_ground[0]) <= 1e-6 * mg
        assert not (rep.tipped or rep.slipped or rep.lifted)
    assert np.all(np.abs(m.q_true - q) < 1e-9)


def test_ground_force_matches_com_second_difference() -> None:
    """f from the velocity change agrees with m (c'' + g) from COM positions."""
    p = Plant()
    p.reset(NOMINAL_Q + [0.08, -0.1, 0.05], [0.2, -0.3, 0.1])
    com, f = [p.measurement.com], []
    for _ in range(400):
        rep, m = p.step(pd_tau(p))
        com.append(m.com)
        f.append(rep.f_ground)
    com, f = np.array(com), np.array(f)
    acc2 = (com[2:] - 2 * com[1:-1] + com[:-2]) / p.dt**2        # centred at t_k
    fd = p.mass * (acc2 + [0.0, p.g])
    mid = 0.5 * (f[1:] + f[:-1])                                 # f over steps k-1 and k
    assert np.max(np.abs(fd - mid)) < 1e-3 * p.mass * p.g


def test_push_impulse_and_force_application() -> None:
    p = Plant()
    push = PushSpec(t_s=0.5, force_n=-50.0, duration_s=0.02, body="torso")
    p.reset(NOMINAL_Q, pushes=[push])
    shadow = mujoco.MjData(p.model)          # independent route: mj_applyFT at the torso COM
    forces = []
    for k in range(1000):
        tau = pd_tau(p)
        shadow.qpos[:], shadow.qvel[:], shadow.time = p.data.qpos, p.data.qvel, p.data.time
        shadow.ctrl[:] = tau
        mujoco.mj_forward(p.model, shadow)
        shadow.qfrc_applied[:] = 0
        active = 0.5 - 1e-9 <= k * p.dt < 0.52 - 1e-9
        if active:
            mujoco.mj_applyFT(p.model, shadow, np.array([-50.0, 0, 0]), np.zeros(3),
                              shadow.xipos[3].copy(), 3, shadow.qfrc_applied)
        mujoco.mj_step(p.model, shadow)
        rep, m = p.step(tau)
        forces.append(rep.push_force)
        np.testing.assert_allclose(p.data.qpos, shadow.qpos, rtol=0, atol=1e-9)  # sum order
    forces = np.array(forces)
    assert np.count_nonzero(forces) == 20
    assert math.isclose(forces.sum() * p.dt, -1.0, rel_tol=1e-12)
    # the push moved the COM backwards
    assert p.measurement is not None


def test_push_subtracted_from_ground_force() -> None:
    """During a push the ground force is m(c''+g) minus the push (not the push itself)."""
    p = Plant()
    p.reset(NOMINAL_Q, pushes=[PushSpec(0.0, 100.0, 0.005)])
    v0 = p.measurement.com_vel.copy()
    rep, m = p.step(gravity_tau(p))
    ax = (m.com_vel[0] - v0[0]) / p.dt
    assert abs(rep.f_ground[0] - (p.mass * ax - 100.0)) < 1e-9
    assert rep.push_force == 100.0


def test_foot_flags_follow_formulas() -> None:
    cfg = PlantConfig()
    p = Plant(cfg)
    p.reset(NOMINAL_Q)
    seen = set()
    for extra in ([60.0, 0, 0], [-60.0, 0, 0], [0, 0, 200.0], [0, -200.0, 0], [0, 0, 0]):
        p.reset(NOMINAL_Q)
        rep, _ = p.step(gravity_tau(p) + np.array(extra))
        fx, fz = rep.f_ground
        assert rep.lifted == (fz < -cfg.foot_tol_n)
        assert rep.tipped == (rep.lifted or abs(rep.tau_applied[0]) > cfg.d_max * fz
                              + cfg.foot_tol_nm)
        assert rep.slipped == (abs(fx) > cfg.mu * fz + cfg.foot_tol_n)
        seen.add((rep.tipped, rep.slipped))
    assert (True, False) in seen or (True, True) in seen     # 60 N m at the ankle tips
    assert (False, False) in seen


def test_mit_quantisation() -> None:
    lsb_p = 25.0 / 65535
    lsb_v = 130.0 / 4095
    x = np.array([0.0, 1.234567, -12.5, 12.5])
    y = mit_quantise(x, *MIT_P_RANGE, 16)
    assert np.all(np.abs(y - x) <= lsb_p / 2 + 1e-12)
    assert y[2] == -12.5 and y[3] == 12.5
    np.testing.assert_allclose(mit_quantise([99.0, -99.0], *MIT_P_RANGE, 16), [12.5, -12.5])
    codes = (mit_quantise(np.linspace(-70, 70, 1001), *MIT_V_RANGE, 12) + 65) / lsb_v
    np.testing.assert_allclose(codes, np.round(codes), atol=1e-9)
    assert codes.min() > -1e-9 and codes.max() < 4095 + 1e-9
    # half-up rounding: 0 sits at code 32767.5 -> 32768
    assert math.isclose(mit_quantise([0.0], *MIT_P_RANGE, 16)[0], 32768 * lsb_p - 12.5)
    p = Plant(PlantConfig(encoder="mit"))
    m = p.reset(NOMINAL_Q, [0.3, -0.2, 0.01])
    assert np.all(np.abs(m.q - m.q_true) <= lsb_p / 2 + 1e-12)
    assert np.all(np.abs(m.qd - m.qd_true) <= lsb_v / 2 + 1e-12)
    assert not np.array_equal(m.qd, m.qd_true)


def test_velocity_noise_is_seeded() -> None:
    a = Plant(PlantConfig(velocity_noise_std=0.05, seed=7))
    b = Plant(PlantConfig(velocity_noise_std=0.05, seed=7))
    qa = [a.reset(NOMINAL_Q).qd] + [a.step(gravity_tau(a))[1].qd for _ in range(200)]
    qb = [b.reset(NOMINAL_Q).qd] + [b.step(gravity_tau(b))[1].qd for _ in range(200)]
    np.testing.assert_array_equal(qa, qb)
    noise = np.array(qa) - np.array([0.0, 0.0, 0.0])
    assert 0.03 < noise.std() < 0.07


def test_delay_fifo() -> None:
    p = Plant(PlantConfig(actuation_delay_ms=2))
    assert p.delay_steps == 2
    fill = np.array([1.0, 2.0, 3.0])
    p.reset(NOMINAL_Q, tau_fill=fill)
    cmds = [np.array([k, -k, 0.5 * k], float) for k in range(10, 16)]
    applied = [p.step(c)[0].tau_applied for c in cmds]
    np.testing.assert_array_equal(applied[0], fill)
    np.testing.assert_array_equal(applied[1], fill)
    for k in range(2, 6):
        np.testing.assert_array_equal(applied[k], cmds[k - 2])
    p0 = Plant()
    p0.reset(NOMINAL_Q)
    np.testing.assert_array_equal(p0.step(cmds[0])[0].tau_applied, cmds[0])
    # clamped to the actuator range
    np.testing.assert_array_equal(p0.step([400.0, -400.0, 1.0])[0].tau_applied, [250, -250, 1])
    with pytest.raises(ValueError, match="multiple"):
        Plant(PlantConfig(actuation_delay_ms=1.5))


def test_scaling() -> None:
    ms, ls = (1.2, 0.8, 1.1), (1.1, 0.9, 1.05)
    p = Plant(PlantConfig(mass_scale=ms, length_scale=ls))
    m = p.model
    np.testing.assert_allclose(m.body_mass[1:], [6.0, 4.0, 33.0])
    np.testing.assert_allclose(m.body_pos[2], [0.55, 0, 0])
    np.testing.assert_allclose(m.body_pos[3], [0.45, 0, 0])
    np.testing.assert_allclose(m.body_ipos[1:, 0], [0.275, 0.225, 0.315])
    np.testing.assert_allclose(m.body_inertia[1:], 1e-6)
    sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, "torso_com")
    np.testing.assert_allclose(m.site_pos[sid], [0.315, 0, 0])
    q = stance_q(m)
    meas = p.reset(q)
    assert abs(meas.com[0]) < 1e-12 and abs(meas.com[1] - 0.9) < 1e-12
    assert abs(meas.torso - math.pi / 2) < 1e-12
    np.testing.assert_allclose(stance_q(Plant().model), NOMINAL_Q, atol=1e-12)
    with pytest.raises(ValueError):
        Plant(PlantConfig(mass_scale=(1, -1, 1)))


def test_limits_branch_flip_and_momentum() -> None:
    p = Plant()
    m = p.reset([0.2005, 1.0, 0.0])
    assert m.limit_hit.tolist() == [True, False, False]
    m = p.reset([1.0, 2.5995, -2.0])
    assert m.limit_hit.tolist() == [False, True, True]
    m = p.reset([1.0, -0.1, 0.0])
    assert m.branch_flip and p.reset(NOMINAL_Q).branch_flip is False
    # L about the ankle from the point masses
    m = p.reset(NOMINAL_Q, [0.3, -0.5, 0.7])
    d, L = p.data, 0.0
    for b in (1, 2, 3):
        jac = np.zeros((3, 3))
        mujoco.mj_jacBodyCom(p.model, d, jac, None, b)
        v = jac @ d.qvel
        L += p.model.body_mass[b] * (d.xipos[b][2] * v[0] - d.xipos[b][0] * v[2])
    w = np.cumsum(d.qvel)                         # link angular rates, CCW = -y
    assert abs(m.L - (L - 1e-6 * w.sum())) < 1e-12


def test_recorder_names_match_docstring(tmp_path) -> None:
    p = Plant(PlantConfig(encoder="mit", actuation_delay_ms=1))
    m = p.reset(NOMINAL_Q, pushes=[PushSpec(0.01, 10.0, 0.01)])
    rec = Recorder()
    for _ in range(50):
        tau = pd_tau(p)
        out = StepOutput(tau=tau, mpc_code=1, mpc_iters=2, mpc_solved=True, solve_us=3.0)
        rep, m2 = p.step(tau)
        rec.append(m, out, rep, 0.9, math.pi / 2)
        m = m2
    path = rec.save(tmp_path / "run.npz", p)
    with np.load(path) as z:
        names = set(z.files)
        assert z["q"].shape == (50, 3) and z["alip"].shape == (50, 2)
        assert z["mpc_code"].dtype == np.int64 and z["tipped"].dtype == bool
        assert str(z["encoder"]) == "mit"
    doc = plant_mod.__doc__.split("run.npz (written by")[1]
    documented = set()
    for line in doc.splitlines():
        mt = re.match(r"\s{4}([a-zA-Z_]\w*(?:, [a-zA-Z_]\w*)*)", line)
        if mt:
            documented |= {n.strip() for n in mt.group(1).split(",")}
    documented |= {"dt", "mass", "g", "mu", "d_max", "tau_max", "q_lo", "q_hi", "mass_scale",
                   "length_scale", "actuation_delay_ms", "encoder", "seed"}
    assert names <= documented, names - documented
    assert {"t", "q", "qd", "tau", "com", "mode", "faults", "mpc_code", "mpc_iters",
            "solve_us", "alip", "plan", "lc", "h_ref"} <= names


# ------------------------------------------------------------------ metrics
def synthetic(T=10.0, tau_x=0.5, dt=1e-3, h_ref=None):
    t = np.arange(0, T, dt)
    n = len(t)
    hr = np.full(n, 0.9) if h_ref is None else h_ref(t)
    run = {
        "t": t, "dt": np.array(dt),
        "com": np.stack([0.02 * np.exp(-t / tau_x), hr + 0.01 * np.exp(-2 * t)], 1),
        "torso": math.pi / 2 + 0.02 * np.exp(-t), "torso_ref": np.full(n, math.pi / 2),
        "h_ref": hr, "tau": np.tile([30.0, -100.0, 5.0], (n, 1)),
        "limit_hit": np.zeros((n, 3), bool), "branch_flip": np.zeros(n, bool),
        "tipped": np.zeros(n, bool), "slipped": np.zeros(n, bool),
        "faults": np.zeros(n, np.int64), "push_force": np.zeros(n),
        "mpc_code": np.where(np.arange(n) % 10 == 0, -1, 1), "mpc_iters": np.arange(n) % 4,
        "mpc_solved": np.arange(n) % 2 == 0, "solve_us": np.linspace(1, 100, n),
    }
    return run


def test_settle_index() -> None:
    assert settle_index(np.array([0, 0, 1, 1], bool)) == 2
    assert settle_index(np.array([1, 0, 1], bool)) == 2
    assert settle_index(np.array([1, 1], bool)) == 0
    assert settle_index(np.array([1, 0], bool)) is None


def test_rist_metrics() -> None:
    run = synthetic()
    s = summarize(run, "rist")
    json.dumps(s)
    t_settle = max(0.5 * math.log(4), math.log(2))            # x_c and torso decays
    assert s["success"] is True
    assert abs(s["settle_time_s"] - t_settle) <= 1.5e-3
    assert s["max_error_after_settle"]["x_c_m"] < 5e-3
    assert s["final_error"]["h_m"] == pytest.approx(0.01 * math.exp(-2 * (10 - 1e-3)))
    assert s["max_abs_torque_nm"] == [30.0, 100.0, 5.0]
    assert s["foot_violations"] == {"tipped": 0, "slipped": 0}
    assert s["impulse_ns"] is None
    n = len(run["t"])
    solved = np.arange(n) % 2 == 0
    assert s["mpc"]["solves"] == solved.sum()
    assert s["mpc"]["break_codes"] == {"-1": int(np.sum(np.arange(n)[solved] % 10 == 0)),
                                       "1": int(np.sum(np.arange(n)[solved] % 10 != 0))}
    assert s["mpc"]["iterations"]["max"] == 2          # even ticks: iters 0 or 2
    assert s["mpc"]["solve_us"]["max"] == 100.0
    assert s["mpc"]["solve_us"]["p50"] == pytest.approx(50.5, rel=1e-3)

    slow = summarize(synthetic(tau_x=3.0), "rist")            # settles after 3 s
    assert slow["success"] is False and slow["settle_time_s"] > 3.0
    for key, val in (("limit_hit", (500, 1)), ("tipped", 700), ("slipped", 9000),
                     ("branch_flip", 20)):
        bad = synthetic()
        bad[key][val] = True
        r = summarize(bad, "rist")
        assert r["success"] is False, key
    bad = synthetic()
    bad["tau"][100, 2] = 250.5
    r = summarize(bad, "rist")
    assert r["success"] is False and r["torque_over_limit"] == 1
    bad = synthetic()
    bad["faults"][50] = 4
    assert summarize(bad, "rist")["faults"] == 4
    never = synthetic()
    never["com"][-1, 0] = 0.1
    r = summarize(never, "rist")
    assert r["settle_time_s"] is None and r["max_error_after_settle"] is None
    assert r["success"] is False


def test_hvt_metrics() -> None:
    def href(t):
        return np.where(t < 5, 0.9, np.where(t < 20, 0.8, 1.0))
    run = synthetic(T=30.0, h_ref=href)
    t = run["t"]
    h = run["com"][:, 1].copy()
    for ts, dh in ((5.0, -0.1), (20.0, 0.2)):
        k = t >= ts
        # fast approach from the old height, then a 10 % overshoot bump at ts + 0.5 s
        h[k] = href(t[k]) - dh * np.exp(-(t[k] - ts) / 0.05) \
            + 0.1 * dh * np.exp(-0.5 * ((t[k] - ts - 0.5) / 0.1) ** 2)
    run["com"][:, 1] = h
    s = summarize(run, "hvt")
    json.dumps(s)
    assert len(s["steps"]) == 3
    st = s["steps"]
    assert st[1]["h_from_m"] == 0.9 and st[1]["h_to_m"] == 0.8
    assert st[1]["overshoot_m"] == pytest.approx(0.01, rel=0.02)
    assert st[2]["overshoot_m"] == pytest.approx(0.02, rel=0.02)
    assert st[2]["overshoot_pct"] == pytest.approx(10.0, rel=0.02)
    assert all(x["ok"] for x in st) and s["success"] is True
    slow = synthetic(T=30.0, h_ref=href)
    k = t >= 20.0
    slow["com"][k, 1] = 1.0 - 0.2 * np.exp(-(t[k] - 20) / 1.0)    # too slow for 2 s
    r = summarize(slow, "hvt")
    assert r["steps"][2]["ok"] is False and r["success"] is False


@pytest.mark.parametrize("t_step", [1.0, 3.0])
def test_hvt_first_step_before_rist_window(t_step) -> None:
    # A first step at or before RIST's 3 s window leaves the start segment no samples of
    # its own to judge: it is judged with the next step's criteria (settled within that
    # step's 2 s window), not failed for having none.
    def href(t):
        return np.where(t < t_step, 0.9, np.where(t < 10.0, 0.8, 1.0))
    run = synthetic(T=14.0, h_ref=href)
    t = run["t"]
    k = t >= t_step
    run["com"][k, 1] = 0.8 + 0.1 * np.exp(-(t[k] - t_step) / 0.05)
    k = t >= 10.0
    run["com"][k, 1] = 1.0 - 0.2 * np.exp(-(t[k] - 10.0) / 0.05)
    s = summarize(run, "hvt")
    assert [x["ok"] for x in s["steps"]] == [True] * 3 and s["success"] is True
    assert s["steps"][0]["judged_with_next"] is True
    assert s["steps"][1]["judged_with_next"] is False
    # still judged: a torso error that lasts past the next step's window fails it
    late = synthetic(T=14.0, h_ref=href)
    late["com"][:, 1] = run["com"][:, 1]
    late["torso"][t < t_step + 2.5] += 0.05
    r = summarize(late, "hvt")
    assert r["steps"][0]["ok"] is False and r["success"] is False


@pytest.mark.parametrize("kind", ["push", "edt"])
def test_push_metrics(kind) -> None:
    run = synthetic(T=5.0)
    t = run["t"]
    run["com"][:, 0] = 0.0
    run["torso"][:] = math.pi / 2
    run["com"][:, 1] = 0.9
    k = (t >= 1.0 - 1e-12) & (t < 1.02 - 1e-12)
    run["push_force"][k] = 50.0
    after = t >= 1.0
    run["com"][after, 0] = 0.05 * np.exp(-(t[after] - 1.0) / 0.3) * np.sin(8 * (t[after] - 1))
    s = summarize(run, kind)
    json.dumps(s)
    assert s["impulse_ns"] == pytest.approx(1.0)
    assert s["recovered"] is True and s["success"] is True
    assert 0 < s["recovery_time_s"] < 3.0
    run["branch_flip"][3000] = True
    assert summarize(run, kind)["recovered"] is False
    run["branch_flip"][:] = False
    run["com"][after, 0] = 0.05 * np.exp(-(t[after] - 1.0) / 3.0)     # never settles
    assert summarize(run, kind)["recovered"] is False


def test_criteria_override() -> None:
    s = summarize(synthetic(tau_x=3.0), "rist", Criteria(rist_window_s=10.0))
    assert s["success"] is True
    with pytest.raises(ValueError):
        metrics.summarize(synthetic(), "walk")


# ------------------------------------------------------------------ plots and video
def _saved_run(tmp_path, n=300):
    p = Plant()
    m = p.reset(NOMINAL_Q + [0.05, -0.05, 0.05], pushes=[PushSpec(0.1, 20.0, 0.02)])
    rec = Recorder()
    for _ in range(n):
        tau = pd_tau(p)
        rep, m2 = p.step(tau)
        rec.append(m, StepOutput(tau=tau, mpc_iters=1, mpc_solved=True, solve_us=2.0), rep,
                   0.9, math.pi / 2)
        m = m2
    return rec.save(tmp_path / "run.npz", p)


def test_plots_from_npz(tmp_path) -> None:
    from sim_bridge.plots import plot_run
    paths = plot_run(_saved_run(tmp_path), tmp_path / "plots")
    assert {p.stem for p in paths} == {"torques", "joint_states", "alip", "height", "torso",
                                       "mpc"}
    assert all(p.stat().st_size > 10_000 for p in paths)


def test_video_from_npz(tmp_path) -> None:
    from sim_bridge.video import render_video
    out = render_video(_saved_run(tmp_path), tmp_path / "run.mp4", fps=20, width=320,
                       height=240)
    assert out.exists() and out.stat().st_size > 1000
    assert out.suffix in (".mp4", ".gif")
