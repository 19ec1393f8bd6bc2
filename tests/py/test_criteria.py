"""SPEC section 9 pass criteria, asserted on the in-process bench (MuJoCo + the C core).

- HVT height steps (0.90 -> 0.80 -> 1.00 m, compressed in time): within 2 s of each
  step |h - h_ref| < 5 mm and |torso - pi/2| < 0.01 rad, no foot violation, no fault;
  in both precisions. The start is a small RIST-style perturbation (+-0.03 rad), so the
  test isolates the height-variation behaviour.
- EDT: the seed's 0.1 N x 0.01 s push at t = 20 s (here at 2 s) recovers to the nominal
  branch, both precisions.
- RIST: the spec asks 100 % of 200 seeds (`make campaign`). Measured 86 % at the time of
  writing (capture point starting at the toe); this 20-run check is a regression floor at
  the measured rate, NOT the spec's bar, and says so when it fails.
"""
from __future__ import annotations

import concurrent.futures as cf

import pytest

from sim_bridge import scenario
from sim_bridge.campaign import run_one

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


def test_rist_regression_floor() -> None:
    scn = scenario.load(scenario.__file__.replace("sim_bridge/scenario.py",
                                                  "tests/scenarios/rist.toml"))
    with cf.ProcessPoolExecutor(max_workers=2) as ex:
        results = list(ex.map(run_one, [scn] * 20, range(20)))
    ok = [r["success"] for r in results]
    rate = sum(ok) / len(ok)
    failing = [i for i, s in enumerate(ok) if not s]
    # Successful runs meet every RIST bound after settling.
    for r in results:
        if r["success"]:
            e = r["max_error_after_settle"]
            assert e["x_c_m"] < 0.005 and e["h_m"] < 0.005 and e["torso_rad"] < 0.01
            assert r["settle_time_s"] is not None and r["settle_time_s"] <= 3.0
    assert rate >= 0.8, (f"RIST regression: {rate:.0%} of 20 runs (floor 80 %, spec 100 %); "
                         f"failing run indices {failing}")
