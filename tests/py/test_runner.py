"""sim_bridge.runner and the campaign/push-sweep logic, mostly with a fake controller.

A Python PD-plus-gravity "controller" behind the Transport interface checks the wiring
(sequence, time, what the controller is given, the references, the delay-FIFO fill, the
run files) without depending on the firmware's tuning; one short run goes through the C
core to check that its outputs are recorded. The controller's pass criteria are tested
elsewhere.
"""
from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim_bridge import campaign as camp
from sim_bridge.plant import NOMINAL_Q, load_model
from sim_bridge.runner import (TransportUnavailable, load_scenario, make_transport,
                               run_scenario)
from sim_bridge.scenario import ScenarioError, loads
from sim_bridge.transport import ControllerSettings, StepInput, StepOutput

REPO = Path(__file__).resolve().parents[2]
SCEN = REPO / "tests" / "scenarios"
RUN_JSON_KEYS = ("success", "settle_time_s", "final_error", "max_error_after_settle",
                 "max_abs_torque_nm", "joint_limit_hits", "branch_flip", "foot_violations",
                 "impulse_ns", "mpc")


class PdTransport:
    """Gravity compensation plus a joint PD to a fixed pose; logs every call."""

    def __init__(self, q_ref=NOMINAL_Q, kp=(400.0, 300.0, 300.0), kd=(60.0, 40.0, 40.0),
                 scale: float = 1.0):
        self.model = load_model()
        self.data = mujoco.MjData(self.model)
        self.q_ref = np.asarray(q_ref, float)
        self.kp, self.kd = np.asarray(kp), np.asarray(kd)
        self.scale = scale
        self.inputs: list[StepInput] = []
        self.resets: list[ControllerSettings] = []
        self.closed = False

    def gravity(self, q, qd) -> np.ndarray:
        self.data.qpos[:], self.data.qvel[:] = q, qd
        mujoco.mj_forward(self.model, self.data)
        return self.data.qfrc_bias.copy()

    def reset(self, settings: ControllerSettings) -> None:
        self.resets.append(settings)
        self.inputs.clear()

    def step(self, inp: StepInput) -> StepOutput:
        self.inputs.append(StepInput(inp.t_s, inp.seq, np.array(inp.q), np.array(inp.qd),
                                     inp.h_ref, inp.torso_ref, inp.enable))
        tau = self.gravity(inp.q, inp.qd) + self.kp * (self.q_ref - inp.q) - self.kd * inp.qd
        return StepOutput(tau=self.scale * tau, mode=2, mpc_code=1, mpc_iters=1,
                          mpc_solved=inp.seq % 2 == 0, solve_us=1.0 + inp.seq % 7)

    def close(self) -> None:
        self.closed = True


def _scn(text: str):
    return loads(text, "test.toml")


def test_wiring_files_and_json(tmp_path: Path) -> None:
    scn = _scn('kind = "hvt"\nduration_s = 0.6\nseed = 7\n[perturbation]\nq_rad = 0.02\n'
               '[reference]\nheight = [[0.0, 0.9], [0.3, 0.85]]\n[controller]\nhorizon = 10\n')
    tr = PdTransport()
    r = run_scenario(scn, 3, tr, tmp_path, plots=True)
    assert tr.resets == [scn.controller]
    n = len(tr.inputs)
    assert n == 600 and r["ticks"] == 600 and not r["stopped_early"]
    assert [i.seq for i in tr.inputs] == list(range(n))
    assert np.allclose([i.t_s for i in tr.inputs], np.arange(n) * 1e-3, atol=1e-12)
    assert {i.h_ref for i in tr.inputs[:300]} == {0.9}
    assert {i.h_ref for i in tr.inputs[300:]} == {0.85}
    assert all(i.enable and i.torso_ref == scn.reference.torso_rad for i in tr.inputs)
    spec = scn.draw(3)
    assert np.array_equal(tr.inputs[0].q, spec.q0) and np.array_equal(tr.inputs[0].qd,
                                                                    spec.qd0)
    with np.load(tmp_path / "run.npz") as z:
        assert z["t"].shape == (n,) and z["q"].shape == (n, 3)
        assert np.array_equal(z["q_meas"], np.array([i.q for i in tr.inputs]))
        assert np.array_equal(z["h_ref"], [i.h_ref for i in tr.inputs])
        assert np.all(z["mode"] == 2) and np.array_equal(z["mpc_solved"], np.arange(n) % 2 == 0)
        assert np.array_equal(z["solve_us"], 1.0 + np.arange(n) % 7)
        assert int(z["run_index"]) == 3 and int(z["scenario_seed"]) == 7
        assert float(z["dt"]) == 1e-3
    saved = json.loads((tmp_path / "run.json").read_text())
    assert saved["run_index"] == 3 and saved["seed"] == 7 and saved["kind"] == "hvt"
    for k in RUN_JSON_KEYS + ("steps",):
        assert k in saved, k
    assert saved["mpc"]["solves"] == n // 2
    assert saved["mpc"]["break_codes"] == {"1": n // 2}
    assert sorted(saved["files"]["plots"]) == sorted(p.name for p in tmp_path.glob("*.png"))
    assert len(saved["files"]["plots"]) >= 5
    assert r["success"] == saved["success"]


def test_seed_override_changes_the_draw() -> None:
    scn = _scn('kind = "rist"\nduration_s = 0.01\nseed = 1\n[perturbation]\nq_rad = 0.1\n')
    a, b = PdTransport(), PdTransport()
    run_scenario(scn, 0, a, None)
    run_scenario(scn, 0, b, None, seed=2)
    assert not np.array_equal(a.inputs[0].q, b.inputs[0].q)
    assert np.array_equal(b.inputs[0].q, dataclasses.replace(scn, seed=2).draw(0).q0)


def test_delay_fifo_prefilled_with_start_gravity(tmp_path: Path) -> None:
    scn = _scn('kind = "rist"\nduration_s = 0.5\n[plant]\nactuation_delay_ms = 2\n')
    tr = PdTransport()
    run_scenario(scn, 0, tr, tmp_path, plots=False)
    g0 = tr.gravity(NOMINAL_Q, np.zeros(3))
    with np.load(tmp_path / "run.npz") as z:
        ta, tc, q = z["tau_applied"], z["tau"], z["q"]
    assert np.allclose(ta[0], g0, atol=1e-9) and np.allclose(ta[1], g0, atol=1e-9)
    assert np.allclose(ta[2:], np.clip(tc[:-2], -250, 250))
    assert np.max(np.abs(q - NOMINAL_Q)) < 1e-3          # no sag during the delay


def test_stop_on_fail_ends_a_failed_run_early() -> None:
    scn = _scn('kind = "rist"\nduration_s = 2.0\n')
    tr = PdTransport(scale=0.0)               # zero torque: the robot falls
    r = run_scenario(scn, 0, tr, None, plots=False, stop_on_fail=True)
    assert r["stopped_early"] and r["ticks"] < 2000 and r["success"] is False
    full = run_scenario(scn, 0, PdTransport(scale=0.0), None, plots=False)
    assert full["success"] is False and full["ticks"] <= 2000


def test_inproc_outputs_recorded(tmp_path: Path) -> None:
    scn = load_scenario(SCEN / "rist.toml", duration_s=0.3)
    tr = make_transport("inproc", scn.controller)
    r = run_scenario(scn, 0, tr, tmp_path, plots=False)
    tr.close()
    with np.load(tmp_path / "run.npz") as z:
        assert z["mpc_solved"].any() and np.all(z["solve_us"] > 0)
        assert set(np.unique(z["mode"])) <= {0, 1, 2, 3}
        assert np.any(z["alip"] != 0) and np.any(z["plan"] != 0) and np.any(z["lc"] != 0)
        assert np.allclose(z["com_ctrl"][:, 1], z["com"][:, 1], atol=0.02)
    assert r["mpc"]["solves"] > 0 and sum(r["mpc"]["break_codes"].values()) == \
        r["mpc"]["solves"]
    for k in ("p50", "p99", "max"):
        assert r["mpc"]["solve_us"][k] > 0


def test_make_transport_names() -> None:
    from sim_bridge.inproc import InprocTransport
    t = make_transport("inproc", ControllerSettings(horizon=10))
    assert isinstance(t, InprocTransport) and t.settings.horizon == 10
    with pytest.raises(TransportUnavailable, match="unknown transport 'bogus'"):
        make_transport("bogus")


def test_hil_transport_needs_hil_module(monkeypatch: pytest.MonkeyPatch) -> None:
    import sys
    monkeypatch.setitem(sys.modules, "sim_bridge.hil", None)     # as if not installed
    for name in ("lcm", "can"):
        with pytest.raises(TransportUnavailable, match="sim_bridge.hil"):
            make_transport(name)


def test_hil_transport_comes_from_hil_module(monkeypatch: pytest.MonkeyPatch) -> None:
    import importlib.machinery
    import sys
    import types
    fake = types.ModuleType("sim_bridge.hil.transports")
    fake.__spec__ = importlib.machinery.ModuleSpec("sim_bridge.hil.transports", None)
    made = []
    fake.make_transport = lambda name, settings: made.append((name, settings)) or "T"
    monkeypatch.setitem(sys.modules, "sim_bridge.hil.transports", fake)
    st = ControllerSettings(horizon=5)
    assert make_transport("can", st) == "T" and made == [("can", st)]


def test_duration_override_is_validated() -> None:
    s = load_scenario(SCEN / "rist.toml", duration_s=1.5)
    assert s.duration_s == 1.5 and s.kind == "rist"
    with pytest.raises(ScenarioError, match=r"height.*entry 1.*duration"):
        load_scenario(SCEN / "hvt.toml", duration_s=3.0)
    with pytest.raises(ScenarioError, match="duration_s"):
        load_scenario(SCEN / "rist.toml", duration_s=-1.0)


# ---------------------------------------------------------------- campaign logic
def _fake_run(i: int, ok: bool, codes: dict, settle: float | None, xc: float) -> dict:
    return {"run_index": i, "success": ok, "settle_time_s": settle,
            "final_error": {"x_c_m": xc, "h_m": 1e-4, "torso_rad": 1e-3},
            "max_error_after_settle": None if settle is None else
            {"x_c_m": xc, "h_m": 2e-4, "torso_rad": 2e-3},
            "max_abs_torque_nm": [10.0 * i, 20.0, 30.0], "joint_limit_hits": 0,
            "branch_flip": False, "foot_violations": {"tipped": int(not ok), "slipped": 0},
            "faults": 0, "mpc": {"solves": sum(codes.values()), "break_codes": codes,
                                 "iterations": {"mean": 1.5, "max": 2 + i},
                                 "solve_us": {"p50": 10.0 + i, "p99": 20.0 + i,
                                              "max": 30.0 + i}}}


def test_aggregate_and_table() -> None:
    rs = [_fake_run(0, True, {"0": 5, "1": 3}, 1.0, 1e-3),
          _fake_run(1, False, {"1": 2, "-1": 4}, None, 9e-3),
          _fake_run(2, True, {"2": 1}, 2.0, 2e-3),
          {"run_index": 3, "success": False, "error": "RuntimeError: boom"}]
    a = camp.aggregate(rs)
    assert a["runs"] == 4 and a["successes"] == 2 and a["success_rate"] == 0.5
    assert a["failing_seeds"] == [1, 3] and a["errored_seeds"] == [3]
    assert a["mpc"]["break_codes"] == {"-1": 4, "0": 5, "1": 5, "2": 1}
    assert a["mpc"]["solves"] == 15 and a["mpc"]["iterations"]["max"] == 4
    assert a["mpc"]["solve_us"] == {"p50_median": 11.0, "p99_max": 22.0, "max": 32.0}
    assert a["worst_final_error"]["x_c_m"] == 9e-3
    assert a["worst_error_after_settle"]["x_c_m"] == 2e-3
    assert a["settle_time_s"]["min"] == 1.0 and a["settle_time_s"]["max"] == 2.0
    assert a["never_settled"] == 1 and a["foot_violation_runs"] == 1
    assert a["max_abs_torque_nm"] == [20.0, 20.0, 30.0]
    t = camp.summary_table("x", a)
    assert "50.0 %" in t and "1, 3" in t and "-1:4" in t


def test_campaign_counts_runs_by_initial_capture_point() -> None:
    rs = [dict(_fake_run(i, ok, {"1": 1}, 1.0, 1e-3), initial_capture_point_m=cp,
               clean=clean)
          for i, (ok, clean, cp) in enumerate([(True, True, 0.01), (True, True, -0.049),
                                               (False, True, 0.05), (False, False, -0.095),
                                               (False, False, 0.11), (False, False, -0.2)])]
    bands = camp.aggregate(rs)["by_initial_capture_point"]
    assert [(b["lo_m"], b["hi_m"]) for b in bands] == [
        (0.0, 0.05), (0.05, 0.07), (0.07, 0.09), (0.09, 0.11), (0.11, None)]
    assert [(b["successes"], b["clean_runs"], b["runs"]) for b in bands] == [
        (2, 2, 2), (0, 1, 1), (0, 0, 0), (0, 0, 1), (0, 0, 2)]
    t = camp.summary_table("x", dict(camp.aggregate(rs), oracle_model=True))
    assert "0-50 mm 2/2/2  50-70 mm 0/1/1  90-110 mm 0/0/1  110- mm 0/0/2" in t
    assert "70-90" not in t and "oracle model" in t


def test_bisection_finds_the_threshold(monkeypatch: pytest.MonkeyPatch) -> None:
    limits = {1: 13.7, -1: 4.2}
    calls = []

    def fake_probe(scn, impulse, direction, transport="inproc"):
        calls.append((direction, impulse))
        return {"impulse_ns": direction * impulse, "recovered": impulse <= limits[direction]}

    monkeypatch.setattr(camp, "probe_push", fake_probe)
    scn = load_scenario(SCEN / "push.toml")
    for d, lim in limits.items():
        r = camp.bisect_push(scn, d, start_ns=5.0, iters=12)
        lo, hi = r["bracket_ns"]
        assert lo <= lim < hi and hi - lo < 20.0 / 2**11
        assert r["impulse_ns"] == lo
    r = camp.bisect_push(scn, 1, start_ns=5.0, iters=3, max_ns=12.0)
    assert r["impulse_ns"] == 10.0 and r["bracket_ns"][1] is None


def test_probe_push_applies_the_impulse(monkeypatch: pytest.MonkeyPatch) -> None:
    seen = {}
    real = camp.run_scenario

    def spy(scn, index, transport, out_dir, **kw):
        seen.update(scn=scn, kw=kw)
        return real(scn, index, transport, out_dir, **kw)

    monkeypatch.setattr(camp, "run_scenario", spy)
    scn = load_scenario(SCEN / "push.toml", duration_s=1.2)
    r = camp.probe_push(scn, 0.5, -1)
    (p,) = seen["scn"].pushes
    assert seen["scn"].kind == "push" and seen["kw"]["stop_on_fail"] is True
    assert (p.t_s, p.duration_s, p.body, p.direction) == (1.0, 0.02, "torso", -1)
    assert math.isclose(p.impulse_ns, -0.5)
    assert r["impulse_ns"] == -0.5 and isinstance(r["recovered"], bool)


def test_ankle_bound_formula() -> None:
    h = camp.push_height("torso")
    m = load_model()
    d = mujoco.MjData(m)
    d.qpos[:] = NOMINAL_Q
    mujoco.mj_forward(m, d)
    assert math.isclose(h, d.xipos[3, 2], rel_tol=1e-12) and 1.0 < h < 1.1
    assert math.isclose(camp.ankle_bound_ns(h), 40 * 0.9 * math.sqrt(9.81 / 0.9) * 0.1 / h)
