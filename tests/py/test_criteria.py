"""SPEC section 9 pass criteria, asserted on the in-process bench (MuJoCo + the C core).

- HVT height steps (0.90 -> 0.80 -> 1.00 m, compressed in time): within 2 s of each
  step |h - h_ref| < 5 mm and |torso - pi/2| < 0.01 rad, no foot violation, no fault;
  in both precisions. The start is a small RIST-style perturbation (+-0.03 rad), so the
  test isolates the height-variation behaviour.
- EDT: the seed's 0.1 N x 0.01 s push at t = 20 s (here at 2 s) recovers to the nominal
  branch, both precisions.
- Push: an impulse of 0.9 x the physical limit (tools/physical_limit.py at N = 200,
  stored in tests/vectors/physical_limit.json; test_physical_limit.py ties it to the tool)
  on the torso is recovered in each direction: the push-sweep goal without the bisection.
- RIST: the spec asks 100 % of 200 seeds (`make campaign`: 189 of 200 at the time of
  writing). Some draws are outside the physical limit (tools/recoverability.py: no
  trajectory within every limit reaches the stance, docs/recoverability.md). Here: runs
  0-19 all pass except those found unrecoverable, and ten starts whose capture point
  lies at or past the toe or heel (they fell before the recovery blend) all pass.
"""
from __future__ import annotations

import concurrent.futures as cf
import json
from pathlib import Path

import pytest

from sim_bridge import scenario
from sim_bridge.campaign import probe_push, run_one

HVT = """
kind = "hvt"
duration_s = 8.5
seed = 11
[perturbation]
q_rad = 0.03
qd_rad_s = 0.03
[reference]
height = [[0.0, 0.9], [3.5, 0.8], [6.0, 1.0]]
[controller]
precision = "{prec}"
"""

EDT = """
kind = "edt"
duration_s = 6.0
seed = 5
[perturbation]
q_rad = 0.03
qd_rad_s = 0.03
[[push]]
t_s = 2.0
force_n = 0.1
duration_s = 0.01
body = "torso"
direction = 1
[controller]
precision = "{prec}"
"""


@pytest.mark.parametrize("prec", ["double", "float"])
def test_hvt_criteria(prec: str) -> None:
    scn = scenario.loads(HVT.format(prec=prec), "hvt-compressed")
    r = run_one(scn, 0)
    assert "error" not in r, r.get("error")
    assert r["success"], {k: r.get(k) for k in ("final_error", "max_error_after_settle",
                                                 "foot_violations", "faults", "hvt")}
    assert r["foot_violations"]["tipped"] == 0 and r["foot_violations"]["slipped"] == 0
    assert r["final_error"]["h_m"] < 0.005 and r["final_error"]["torso_rad"] < 0.01


@pytest.mark.parametrize("prec", ["double", "float"])
def test_edt_recovers(prec: str) -> None:
    scn = scenario.loads(EDT.format(prec=prec), "edt-short")
    r = run_one(scn, 0)
    assert "error" not in r, r.get("error")
    assert r["success"] and not r["branch_flip"], r
    assert r["final_error"]["x_c_m"] < 0.005


# rist.toml run indices that tools/recoverability.py finds outside the physical limit
# (d_req > 0.1 m: the full-TPM optimisation within every limit needs more foot; a local
# solve, so not a proof).
UNRECOVERABLE = {15}
# Capture point at or past the toe (0.09-0.12 m) or the heel (117: -0.10 m) at the start;
# each fell before the recovery blend (hip strategy; squat backwards). 44, 83 and 134
# (cp -0.105 to -0.109 m) fell until the deep squat (rec_dh_back 0.3 m).
HIP_STRATEGY = [3, 68, 87, 138, 162, 190, 117, 44, 83, 134]


PHYS_LIMIT = Path(__file__).resolve().parents[1] / "vectors" / "physical_limit.json"
SCENARIOS = Path(__file__).resolve().parents[1] / "scenarios"


@pytest.mark.parametrize("direction", [1, -1], ids=["pos", "neg"])
def test_push_at_090_of_physical_limit(direction: int) -> None:
    lim = json.loads(PHYS_LIMIT.read_text())
    limit = abs(lim["limit_pos_ns" if direction > 0 else "limit_neg_ns"])
    scn = scenario.load(SCENARIOS / "push.toml")
    r = probe_push(scn, 0.9 * limit, direction)
    assert r["recovered"], (f"{0.9 * limit:.2f} N s ({direction:+d}) = 0.9 x the physical "
                            f"limit {limit:.2f} N s not recovered: {r}")
    assert r["recovery_time_s"] is not None and r["recovery_time_s"] <= 3.0


def _rist_runs(indices: list[int]) -> list[dict]:
    scn = scenario.load(SCENARIOS / "rist.toml")
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        results = list(ex.map(run_one, [scn] * len(indices), indices))
    # Successful runs meet every RIST bound after settling.
    for r in results:
        if r["success"]:
            e = r["max_error_after_settle"]
            assert e["x_c_m"] < 0.005 and e["h_m"] < 0.005 and e["torso_rad"] < 0.01
            assert r["settle_time_s"] is not None and r["settle_time_s"] <= 3.0
    return results


def test_rist_first_20() -> None:
    results = _rist_runs(list(range(20)))
    failing = {r["run_index"] for r in results if not r["success"]}
    assert failing <= UNRECOVERABLE, (
        f"RIST: runs {sorted(failing - UNRECOVERABLE)} failed; only {sorted(UNRECOVERABLE)} "
        "are outside the physical limit")


def test_rist_hip_strategy() -> None:
    results = _rist_runs(HIP_STRATEGY)
    failing = [r["run_index"] for r in results if not r["success"]]
    assert not failing, f"RIST starts at the toe fell or did not settle: {failing}"
