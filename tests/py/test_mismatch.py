"""Robustness to model error (issue 12): the plant's error keys, the mismatch criteria and
the offset-free estimator of the core, in closed loop on MuJoCo.

The controller is never told the plant's errors. The plants and pushes here are chosen
by hand; none of them is a draw of a tuning seed (tuning used base seed 1000 of the
scenario files, docs/firmware.md "Model error"); the scenario sample uses the files' own
seeds.
"""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim_bridge import metrics, scenario
from sim_bridge.plant import NOMINAL_Q, Plant, PlantConfig, mismatched_keys, nominal_com
from sim_bridge.runner import make_transport, run_scenario

SCN = Path(__file__).resolve().parents[1] / "scenarios"
G = 9.81
M_NOM = 40.0


def run(text: str, tmp: Path, index: int = 0) -> tuple[dict, dict]:
    """One run of a scenario given as TOML text: (run JSON, run.npz arrays)."""
    scn = scenario.loads(text)
    tr = make_transport("inproc", scn.controller)
    try:
        res = run_scenario(scn, index, tr, tmp, plots=False)
    finally:
        tr.close()
    with np.load(tmp / "run.npz") as z:
        return res, {k: z[k] for k in z.files}


def torso_com_height(q: np.ndarray) -> float:
    """Height of the nominal torso COM (m) from joint angles q (rad)."""
    th = np.cumsum(q)
    return float(0.5 * math.sin(th[0]) + 0.5 * math.sin(th[1]) + 0.3 * math.sin(th[2]))


# ---------------------------------------------------------------- the oracle diagnostic
def test_oracle_model_tells_the_controller_its_plant(tmp_path):
    """--oracle-model: the controller's COM is the real one; without it, off by centimetres."""
    text = ('kind = "rist"\nduration_s = 0.02\n[plant]\n'
            'mass_scale = [1.2, 0.8, 1.15]\nlength_scale = [0.92, 1.08, 1.05]\n')
    scn = scenario.loads(text)
    got = {}
    for oracle in (False, True):
        tr = make_transport("inproc", scn.controller)
        try:
            res = run_scenario(scn, 0, tr, tmp_path / str(oracle), plots=False,
                               oracle_model=oracle)
        finally:
            tr.close()
        with np.load(tmp_path / str(oracle) / "run.npz") as z:
            got[oracle] = (res, z["com_ctrl"][0].copy(), z["com"][0].copy(), z["com_vel"][0])
    res, ctrl, real, vel = got[True]
    assert res["oracle_model"] == {"mass_kg": pytest.approx([6.0, 4.0, 34.5]),
                                   "length_m": pytest.approx([0.46, 0.54, 0.63])}
    assert np.abs(ctrl - real).max() < 1e-6
    assert np.abs(got[False][1] - real).max() > 0.01 and "oracle_model" not in got[False][0]
    assert res["initial_capture_point_m"] == pytest.approx(
        real[0] + vel[0] / math.sqrt(G / real[1]))


def test_oracle_model_refuses_what_the_model_cannot_hold():
    from sim_bridge.runner import TransportUnavailable, tell_plant_model
    with pytest.raises(scenario.ScenarioError, match="payload_kg"):
        tell_plant_model(make_transport("inproc"), PlantConfig(payload_kg=5.0))
    with pytest.raises(scenario.ScenarioError, match="com_offset"):
        tell_plant_model(make_transport("inproc"), PlantConfig(com_offset=(0.5, 0.4, 0.5)))
    with pytest.raises(TransportUnavailable, match="inproc"):
        tell_plant_model(object(), PlantConfig(mass_scale=(1.1, 1.0, 1.0)))


# ---------------------------------------------------------------- the plant's errors
def test_plant_error_keys_change_the_robot():
    nom = Plant(PlantConfig())
    p = Plant(PlantConfig(payload_kg=7.0, com_offset=(0.5, 0.4, 0.6),
                          torque_scale=(1.1, 1.0, 0.9), joint_friction_nm=(0.2, 0.0, 0.3),
                          ground_slope_rad=0.03))
    assert p.mass == pytest.approx(nom.mass + 7.0)
    m = p.model
    ids = [p.body_ids[n] for n in ("shank", "thigh", "torso")]
    assert m.body_ipos[ids[1], 0] == pytest.approx(0.4 * 0.5)
    assert m.body_ipos[ids[2], 0] == pytest.approx(0.6 * 0.6)
    assert list(m.actuator_gear[:, 0]) == pytest.approx([1.1, 1.0, 0.9])
    assert list(m.dof_frictionloss) == pytest.approx([0.2, 0.0, 0.3])
    # Slope: same joint angles, the torso's elevation (world) and the COM move with it.
    a, b = nom.reset(NOMINAL_Q), Plant(PlantConfig(ground_slope_rad=0.03)).reset(NOMINAL_Q)
    assert b.torso - a.torso == pytest.approx(0.03)
    assert b.com[0] < a.com[0] - 0.02          # toe up: the COM is behind the ankle
    assert np.allclose(b.com_model, nominal_com(NOMINAL_Q)) and abs(a.com_model[0]) < 1e-9
    # Torque scale: a held command gives gear x command at the joint.
    p.reset(NOMINAL_Q)
    rep, _ = p.step([10.0, -20.0, 5.0])
    assert list(rep.tau_applied) == pytest.approx([11.0, -20.0, 4.5])


def test_plant_error_keys_validated_and_reported():
    base = 'kind = "rist"\nduration_s = 1.0\n[plant]\n'
    for bad, key in (("payload_kg = -1.0", "payload_kg"), ("com_offset = 1.2", "com_offset"),
                     ("torque_scale = [1.0, 0.1, 1.0]", "torque_scale"),
                     ("joint_friction_nm = -0.5", "joint_friction_nm"),
                     ("ground_slope_rad = 0.5", "ground_slope_rad"),
                     ("randomize = true\npayload_kg = 3.0", "payload_kg")):
        with pytest.raises(scenario.ScenarioError, match=key):
            scenario.loads(base + bad)
    scn = scenario.load(SCN / "mismatch_stand.toml")
    for i in range(20):
        c = scn.draw(i).plant
        assert 0.0 <= c.payload_kg <= 5.0 and abs(c.ground_slope_rad) <= 0.02
        assert all(0.47 <= x <= 0.53 for x in c.com_offset)
        assert all(0.95 <= x <= 1.05 for x in c.torque_scale)
        assert all(0.0 <= x <= 0.3 for x in c.joint_friction_nm)
        assert set(mismatched_keys(c)) >= {"mass_scale", "payload_kg", "ground_slope_rad"}
    # The new keys draw from a generator of their own: the old keys' draws are unchanged.
    old = scenario.load(SCN / "mismatch.toml")
    rng = np.random.default_rng([old.seed, 3])
    rng.uniform(-1, 1, 3), rng.uniform(-1, 1, 3)
    ms = tuple(float(rng.uniform(0.8, 1.2)) for _ in range(3))
    assert old.draw(3).plant.mass_scale == pytest.approx(ms)
    assert mismatched_keys(scenario.load(SCN / "rist.toml").draw(0).plant) == []


def test_mismatch_criteria_judge_the_model_height():
    t = np.arange(0, 6.0, 1e-3)
    n = len(t)
    com = np.zeros((n, 2)); com[:, 1] = 0.95          # true COM 50 mm high: not judged
    com_model = np.zeros((n, 2)); com_model[:, 1] = 0.9
    com[t < 4.0, 0] = 0.02                             # settles at 4 s: inside 5 s only
    run = dict(t=t, com=com, com_model=com_model, torso=np.full(n, np.pi / 2),
               h_ref=np.full(n, 0.9), tau=np.zeros((n, 3)), limit_hit=np.zeros((n, 3), bool),
               branch_flip=np.zeros(n, bool), tipped=np.zeros(n, bool),
               slipped=np.zeros(n, bool))
    nominal = metrics.summarize(run, "rist")
    assert not nominal["success"] and nominal["criteria"]["set"] == "nominal"
    mm = metrics.summarize(run, "rist", mismatch=["length_scale"])
    assert mm["success"] and mm["criteria"]["set"] == "mismatch"
    assert mm["criteria"]["plant_keys"] == ["length_scale"]
    assert mm["final_error"]["h_true_m"] == pytest.approx(0.05)
    assert mm["settle_time_s"] == pytest.approx(4.0)


# ---------------------------------------------------------------- the estimator, closed loop
def test_estimator_converges_on_a_mismatched_plant(tmp_path):
    """A chosen plant, every error kind at once, started at the nominal stance (the model
    thinks it balanced; the real COM is 54 mm in front of the ankle): within 5 s the real COM is over the
    ankle, the torso upright along gravity and the model height at h_ref, with the
    commanded ankle and hip torques at zero (what makes those observable)."""
    res, r = run("""
kind = "rist"
duration_s = 6.0
[plant]
mass_scale = [1.1, 0.9, 1.12]
length_scale = [1.08, 0.93, 1.03]
payload_kg = 3.0
com_offset = [0.5, 0.52, 0.48]
torque_scale = [1.03, 0.97, 1.02]
joint_friction_nm = [0.1, 0.1, 0.1]
ground_slope_rad = -0.02
encoder = "mit"
velocity_noise_std = 0.01
actuation_delay_ms = 1
""", tmp_path)
    assert r["com"][0, 0] > 0.05, "the start should hold a real COM offset"
    assert res["criteria"]["set"] == "mismatch"
    assert res["success"] and res["settle_time_s"] <= 5.0, res
    assert res["foot_violations"] == {"tipped": 0, "slipped": 0}
    last = r["t"] > 5.0
    # Ankle and hip torques at zero on average (N m), around which the encoder's LSB
    # flips still move them (by about 1 N m).
    assert abs(r["tau"][last, 0].mean()) < 0.5
    assert abs(r["tau"][last, 2].mean()) < 0.5
    # w explains the model's COM error: m g (x_true - x_model) at the end, within friction
    # (0.1 N m) and the encoder's share.
    w = r["est"][-1, 0]
    x_err = r["com"][-1, 0] - r["com_ctrl"][-1, 0]
    assert w == pytest.approx(M_NOM * G * x_err, abs=1.5)


def test_observer_converges_on_a_large_com_error(tmp_path):
    """A plant whose real COM starts 64 mm behind the ankle while the model puts it over
    it (a heavier torso whose COM sits low, long links, a payload, the ground tilted toe
    up): the observer's innovation on the way in is larger than the MIT encoder's noise,
    and must not be taken for a push. Before the gate was sized from est_w_max this run
    never converged (w stalled near -12 N m) and fell at 1.2 s."""
    res, r = run("""
kind = "rist"
duration_s = 8.0
[plant]
mass_scale = [1.0, 0.95, 1.15]
length_scale = [0.92, 1.06, 1.08]
payload_kg = 4.0
com_offset = [0.48, 0.52, 0.47]
torque_scale = [0.98, 0.97, 1.01]
joint_friction_nm = [0.2, 0.15, 0.15]
ground_slope_rad = 0.015
encoder = "mit"
velocity_noise_std = 0.01
actuation_delay_ms = 2
""", tmp_path)
    assert r["com"][0, 0] < -0.06, "the start should hold a large real COM offset"
    assert res["success"] and res["settle_time_s"] <= 5.0, res
    assert res["foot_violations"] == {"tipped": 0, "slipped": 0}
    w = r["est"][-1, 0]
    x_err = r["com"][-1, 0] - r["com_ctrl"][-1, 0]
    assert w < -20.0 and w == pytest.approx(M_NOM * G * x_err, abs=2.0), (w, x_err)


def test_encoder_quantisation_does_not_reach_the_ankle(tmp_path):
    """The model's own robot standing on MIT encoders (velocity LSB 0.032 rad/s) with
    velocity noise and a 2 ms delay: the MPC's L is predicted by the ALIP and corrected
    toward the measured L at est_l_omega, so the LSB's flips do not reach the ankle.
    With the measured L the ankle torque jumped by 12 N m from one tick to the next
    (99th percentile) and rode the toe on those jumps (docs/firmware.md "The MPC's L")."""
    res, r = run("""
kind = "rist"
duration_s = 3.0
[perturbation]
q_rad = 0.02
qd_rad_s = 0.02
[plant]
encoder = "mit"
velocity_noise_std = 0.01
actuation_delay_ms = 2
""", tmp_path)
    assert res["criteria"]["set"] == "mismatch" and res["clean"], res
    t, tau = r["t"], r["tau"]
    jump = np.abs(np.diff(tau[:, 0]))[t[1:] > 0.5]
    assert np.percentile(jump, 99) < 2.0, np.percentile(jump, 99)
    # The ankle torque still follows the real state: it holds the start's offset.
    assert np.max(np.abs(tau[:, 0])) > 3.0


def test_observer_estimates_a_constant_external_torque(tmp_path):
    """A constant 4 N horizontal force on the torso's COM (nominal plant) is a constant
    moment F z about the ankle: the ALIP observer finds it, and the controller leans the
    COM back until the ankle carries no torque: x_c = -F z / (m g)."""
    f = 4.0
    res, r = run(f"""
kind = "push"
duration_s = 7.0
[[push]]
t_s = 1.0
force_n = {f}
duration_s = 6.0
""", tmp_path)
    z = torso_com_height(r["q"][-1])
    w = r["est"][-1, 0]
    assert w == pytest.approx(f * z, rel=0.03), (w, f * z)
    assert r["com"][-1, 0] == pytest.approx(-f * z / (M_NOM * G), abs=5e-4)
    assert abs(r["tau"][-1, 0]) < 0.3
    assert abs(r["est"][900, 0]) < 0.2                   # before the push: nothing to find
    assert res["foot_violations"] == {"tipped": 0, "slipped": 0} and res["faults"] == 0


def test_no_windup_across_a_push_on_a_heavy_robot(tmp_path):
    """A 10 N s forward push (0.02 s on the torso) on a robot with 10 kg at the top of the
    torso, after the estimates converged: it recovers, and the estimates come out of
    the recovery where they went in (the observer treats the impulse as one, the
    torso offset is frozen in recovery, the load scale is clamped)."""
    res, r = run("""
kind = "push"
duration_s = 9.0
[plant]
payload_kg = 10.0
[[push]]
t_s = 4.0
force_n = 500.0
duration_s = 0.02
""", tmp_path)
    assert res["recovered"] and res["foot_violations"] == {"tipped": 0, "slipped": 0}, res
    t, est = r["t"], r["est"]
    before = est[np.searchsorted(t, 3.95)]
    after = est[-1]
    during = est[(t >= 4.0) & (t < 6.0)]
    assert after[0] == pytest.approx(before[0], abs=1.0)      # w (N m)
    assert after[1] == pytest.approx(before[1], abs=0.005)    # torso offset (rad)
    assert after[3] == pytest.approx(before[3], abs=0.03)     # load scale
    assert np.max(np.abs(during[:, 0] - before[0])) < 10.0    # no wind-up during it
    assert np.max(np.abs(during[:, 1] - before[1])) < 0.03     # measured 0.02 while settling
    assert before[3] > 1.15, "the load scale should have found the payload"


def test_mismatch_stand_sample_passes():
    """Ten runs of mismatch_stand.toml at its own seed (not a tuning seed): all pass
    the mismatch criteria, none touches a foot limit."""
    scn = scenario.load(SCN / "mismatch_stand.toml")
    tr = make_transport("inproc", scn.controller)
    try:
        results = [run_scenario(scn, i, tr, None, plots=False) for i in range(10)]
    finally:
        tr.close()
    bad = [(r["run_index"], r["settle_time_s"], r["foot_violations"]) for r in results
           if not r["success"] or r["foot_violations"]["tipped"] or r["foot_violations"]["slipped"]]
    assert not bad, bad
    assert all(r["criteria"]["set"] == "mismatch" for r in results)
