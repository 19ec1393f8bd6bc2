"""`python -m sim_bridge`: run, campaign (local and dask), push-sweep, hil dispatch, and the
refusal of malformed scenarios. Tool behaviour only; the controller's pass criteria are
tested elsewhere.
"""
from __future__ import annotations

import json
import math
import os
import subprocess
import sys
from pathlib import Path

import pytest

from sim_bridge import __main__ as cli

REPO = Path(__file__).resolve().parents[2]
SCEN = REPO / "tests" / "scenarios"
ERR_KEYS = ("x_c_m", "h_m", "torso_rad")


def sb(*args: str, timeout: float = 240.0) -> subprocess.CompletedProcess:
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(filter(None, [str(REPO),
                                                                    os.environ.get("PYTHONPATH")])))
    return subprocess.run([sys.executable, "-m", "sim_bridge", *map(str, args)], cwd=REPO,
                          env=env, capture_output=True, text=True, timeout=timeout)


def last_json(p: subprocess.CompletedProcess) -> dict:
    assert p.returncode == 0, p.stderr[-3000:]
    lines = p.stdout.strip().splitlines()
    assert lines, "no output"
    return json.loads(lines[-1])


def check_run_json(r: dict) -> None:
    assert isinstance(r["success"], bool)
    assert r["settle_time_s"] is None or isinstance(r["settle_time_s"], float)
    for k in ERR_KEYS:
        assert isinstance(r["final_error"][k], float)
    assert r["max_error_after_settle"] is None or set(ERR_KEYS) <= set(
        r["max_error_after_settle"])
    assert len(r["max_abs_torque_nm"]) == 3
    assert isinstance(r["joint_limit_hits"], int) and isinstance(r["branch_flip"], bool)
    assert set(r["foot_violations"]) >= {"tipped", "slipped"}
    assert "impulse_ns" in r
    m = r["mpc"]
    assert m["solves"] > 0 and sum(m["break_codes"].values()) == m["solves"]
    assert all(isinstance(int(c), int) for c in m["break_codes"])
    assert set(m["iterations"]) == {"mean", "max"}
    assert set(m["solve_us"]) == {"p50", "p99", "max"}
    assert 0 < m["solve_us"]["p50"] <= m["solve_us"]["p99"] <= m["solve_us"]["max"]


def test_run_rist_one_seed(tmp_path: Path) -> None:
    out = tmp_path / "rist"
    r = last_json(sb("run", SCEN / "rist.toml", "--out", out, "--seed", "0"))
    check_run_json(r)
    assert r["impulse_ns"] is None and r["kind"] == "rist" and r["run_index"] == 0
    assert r["ticks"] == 10000 and r["transport"] == "inproc"
    assert json.loads((out / "run.json").read_text())["success"] == r["success"]
    assert (out / "run.npz").stat().st_size > 0
    assert len(list(out.glob("*.png"))) >= 5


def test_run_video_and_push_impulse(tmp_path: Path) -> None:
    r = last_json(sb("run", SCEN / "push.toml", "--out", tmp_path, "--duration", "1.1",
                     "--video", "--no-plots"))
    assert math.isclose(r["impulse_ns"], 100.0 * 0.02, rel_tol=1e-9)
    video = r["files"].get("video")
    assert video, r.get("video_error")
    assert (tmp_path / video).stat().st_size > 1000


BAD = {
    "wrong_type": ('kind = "rist"\nduration_s = "ten"\n', "duration_s"),
    "unknown_key": ('kind = "rist"\nduration_s = 2.0\n[perturbation]\nq_rads = 0.1\n',
                    "q_rads"),
    "heights_out_of_order": ('kind = "hvt"\nduration_s = 3.0\n[reference]\n'
                             'height = [[0.0, 0.9], [2.0, 0.8], [1.0, 1.0]]\n', "height"),
    "out_of_range": ('kind = "rist"\nduration_s = 2.0\n[controller]\nhorizon = 99\n',
                          "horizon"),
    "below_firmware_height": ('kind = "hvt"\nduration_s = 3.0\n[reference]\n'
                              'height = [[0.0, 0.9], [1.0, 0.55]]\n', "h_ref_min"),
}


@pytest.mark.parametrize("case,cmd", [(c, "run") for c in sorted(BAD)]
                         + [("unknown_key", "campaign"), ("wrong_type", "push-sweep")])
def test_malformed_scenario_refused(tmp_path: Path, case: str, cmd: str) -> None:
    text, key = BAD[case]
    f = tmp_path / f"{case}.toml"
    f.write_text(text)
    out = tmp_path / "out"
    p = sb(cmd, f, "--out", out)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert key in p.stderr and "scenario refused" in p.stderr
    assert not out.exists()                       # refused before any simulation
    assert p.stdout == ""


@pytest.mark.parametrize("cmd", ["run", "campaign"])
def test_non_utf8_scenario_refused(tmp_path: Path, cmd: str) -> None:
    # Latin-1 bytes (0xE9) in a comment: TOML files are UTF-8.
    f = tmp_path / "latin1.toml"
    f.write_bytes(b'kind = "rist"\nduration_s = 2.0\n# caf\xe9\n')
    out = tmp_path / "out"
    p = sb(cmd, f, "--out", out)
    assert p.returncode == 2, (p.stdout, p.stderr)
    assert "scenario refused" in p.stderr and "UTF-8" in p.stderr
    assert "Traceback" not in p.stderr
    assert not out.exists() and p.stdout == ""


def test_duration_override_refused_by_name() -> None:
    p = sb("run", SCEN / "hvt.toml", "--duration", "3")
    assert p.returncode == 2 and "height" in p.stderr and "duration" in p.stderr


def test_missing_file_and_bad_executor(tmp_path: Path) -> None:
    p = sb("run", tmp_path / "nope.toml")
    assert p.returncode == 2 and "nope.toml" in p.stderr
    p = sb("campaign", SCEN / "rist.toml", "--runs", "2", "--executor", "ray")
    assert p.returncode == 2 and "--executor" in p.stderr


def test_campaign_first_base_seed_and_oracle(tmp_path: Path) -> None:
    p = sb("campaign", SCEN / "mismatch.toml", "--runs", "2", "--first", "5", "--base-seed",
           "1000", "--duration", "0.3", "--workers", "2", "--oracle-model", "--out", tmp_path)
    s = last_json(p)
    assert s["seed"] == 1000 and s["first"] == 5 and s["oracle_model"] is True
    rows = [json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert [(r["run_index"], r["seed"]) for r in rows] == [(5, 1000), (6, 1000)]
    for r in rows:       # each run's own plant, told: the nominal link masses scaled
        ms = r["plant"]["mass_scale"]
        assert r["oracle_model"]["mass_kg"] == pytest.approx([5 * ms[0], 5 * ms[1], 30 * ms[2]])
    assert sum(b["runs"] for b in s["by_initial_capture_point"]) == 2
    p = sb("campaign", SCEN / "mismatch.toml", "--runs", "1", "--oracle-model",
           "--transport", "lcm")
    assert p.returncode == 2 and "inproc" in p.stderr
    p = sb("campaign", SCEN / "payload.toml", "--runs", "1", "--oracle-model")
    assert p.returncode == 2 and "payload_kg" in p.stderr


def check_campaign(s: dict, runs: int) -> None:
    assert s["runs"] == runs and 0.0 <= s["success_rate"] <= 1.0
    assert s["successes"] == runs - len(s["failing_seeds"])
    assert all(isinstance(i, int) and 0 <= i < runs for i in s["failing_seeds"])
    assert s["errored_seeds"] == []
    assert sum(s["mpc"]["break_codes"].values()) == s["mpc"]["solves"] > 0
    assert set(s["settle_time_s"]) == {"min", "median", "p95", "max"}
    assert set(s["worst_final_error"]) == set(ERR_KEYS)
    assert s["mpc"]["solve_us"]["p50_median"] > 0


def test_campaign_local(tmp_path: Path) -> None:
    p = sb("campaign", SCEN / "rist.toml", "--runs", "3", "--duration", "2", "--workers", "2",
           "--out", tmp_path)
    s = last_json(p)
    check_campaign(s, 3)
    assert s["executor"] == "local" and s["duration_s"] == 2.0
    assert "success rate" in p.stdout and "MPC break codes" in p.stdout
    assert "3/3" in p.stderr                      # the tqdm bar
    rows = [json.loads(x) for x in (tmp_path / "runs.jsonl").read_text().splitlines()]
    assert [r["run_index"] for r in rows] == [0, 1, 2]
    for r in rows:
        check_run_json(r)
    assert sorted(r["run_index"] for r in rows if not r["success"]) == s["failing_seeds"]
    assert json.loads((tmp_path / "campaign.json").read_text())["runs"] == 3
    # the same runs on a dask scheduler give the same outcomes (the runs are deterministic)
    from dask.distributed import LocalCluster
    with LocalCluster(n_workers=1, processes=False, threads_per_worker=2, protocol="tcp",
                      host="127.0.0.1", dashboard_address=None) as cluster:
        addr = cluster.scheduler_address.split("://", 1)[1]
        pd = sb("campaign", SCEN / "rist.toml", "--runs", "3", "--duration", "2",
                "--executor", f"dask://{addr}", "--out", tmp_path / "dask")
    d = last_json(pd)
    check_campaign(d, 3)
    assert d["executor"].startswith("dask://")
    assert d["failing_seeds"] == s["failing_seeds"]
    assert d["mpc"]["break_codes"] == s["mpc"]["break_codes"]
    drows = [json.loads(x) for x in (tmp_path / "dask" / "runs.jsonl").read_text().splitlines()]
    assert [r["final_error"] for r in drows] == [r["final_error"] for r in rows]


def test_push_sweep_smoke(tmp_path: Path) -> None:
    lim = tmp_path / "physical_limit.json"
    lim.write_text(json.dumps({"limit_pos_ns": 20.0, "limit_neg_ns": -16.0}))
    p = sb("push-sweep", SCEN / "push.toml", "--iters", "1", "--duration", "2.5",
           "--limit", lim, "--out", tmp_path)
    s = last_json(p)
    h = s["h_push_m"]
    assert 1.0 < h < 1.1
    assert math.isclose(s["ankle_bound_ns"], 40 * 0.9 * math.sqrt(9.81 / 0.9) * 0.1 / h)
    for key, limit in (("pos", 20.0), ("neg", 16.0)):
        j = s[f"impulse_{key}_ns"]
        lo, hi = s[f"bracket_{key}_ns"]
        assert j == lo >= 0.0 and (hi is None or hi > lo)
        probes = s["probes"][key]
        assert all(isinstance(q["recovered"], bool) for q in probes)
        sign = 1 if key == "pos" else -1
        assert all(math.copysign(1, q["impulse_ns"]) == sign for q in probes)
        # the result is the largest recovered probe (or 0 if none recovered)
        rec = [abs(q["impulse_ns"]) for q in probes if q["recovered"]]
        assert j == (max(rec) if rec else 0.0)
        assert s[f"physical_limit_{key}_ns"] == limit
        assert math.isclose(s[f"ratio_{key}"], j / limit)
    assert "ankle-strategy bound" in p.stdout
    assert json.loads((tmp_path / "push_sweep.json").read_text())["ankle_bound_ns"] == \
        s["ankle_bound_ns"]


def test_hil_dispatch(monkeypatch: pytest.MonkeyPatch, capsys) -> None:
    import importlib.machinery
    import types
    fake = types.ModuleType("sim_bridge.hil.cli")
    fake.__spec__ = importlib.machinery.ModuleSpec("sim_bridge.hil.cli", None)
    seen = []
    fake.main = lambda argv: seen.append(argv) or 7
    monkeypatch.setitem(sys.modules, "sim_bridge.hil.cli", fake)
    assert cli.main(["hil", "x.toml", "--transport", "lcm"]) == 7
    assert seen == [["x.toml", "--transport", "lcm"]]
    monkeypatch.setitem(sys.modules, "sim_bridge.hil", None)      # as if not installed
    assert cli.main(["hil", "x.toml"]) == 2
    assert "sim_bridge.hil" in capsys.readouterr().err
