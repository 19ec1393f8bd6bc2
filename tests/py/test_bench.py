"""`make bench-smoke`: the benchmark tools run end to end at tiny sizes and every peer
agrees with the core (docs/bench.md). No timing is asserted: timing is `make bench`'s job.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]


@pytest.fixture(scope="module")
def report(tmp_path_factory: pytest.TempPathFactory) -> dict:
    subprocess.run(["make", "-s", "bench-bin"], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    out = tmp_path_factory.mktemp("bench-smoke")
    subprocess.run([sys.executable, str(ROOT / "tools" / "bench" / "run_bench.py"), "--smoke",
                    "--out", str(out)], cwd=ROOT, check=True, stdout=subprocess.DEVNULL)
    rep = json.loads((out / "report.json").read_text())
    rep["_dir"] = str(out)
    return rep


def test_report_has_the_required_fields(report: dict) -> None:
    for P in ("P20", "P10"):
        c = report["mpc_cold"][P]
        for k in ("median_us", "p99_us", "seed_baseline_median_ms", "ratio_vs_seed_baseline",
                  "ipopt_median_us", "ratio_vs_ipopt"):
            assert c[k] > 0, (P, k)
    assert report["mpc_warm"]["median_us"] > 0 and report["mpc_warm"]["p999_us"] > 0
    for k in ("median_us", "quadprog_median_us", "proxsuite_median_us", "osqp_median_us"):
        assert report["idqp"][k] > 0, k
    assert "max_solution_diff" in report["idqp"]
    assert report["tick"]["median_us"] > 0 and report["tick"]["p999_us"] > 0
    for s in ("newton", "ngd"):
        m = report["montecarlo"][s]
        assert set(m["codes"]) == {"-2", "-1", "0", "1", "2"}
        assert abs(sum(m["codes"].values()) - 1.0) < 1e-9
        assert "diverged" in m and "optimal_frac" in m
    assert {r["what"] for r in report["budgets"]} >= {"MPC cold P=20 median", "ID-QP median"}
    d = Path(report["_dir"])
    for f in ("report.md", "fig_5_1_runtime.png", "fig_5_2_codes.png", "mpc_cold_vs_P.png"):
        assert (d / f).stat().st_size > 0, f


def test_core_cold_solves_reach_the_optimum(report: dict) -> None:
    for P in ("P20", "P10"):
        c = report["mpc_cold"][P]
        assert c["codes"]["-2"] == 0 and c["codes"]["-1"] == 0
        # same minimiser as IPOPT and the seed baseline, from the same guess
        assert c["ipopt_max_abs_dV"] < 1e-4
        assert c["ipopt_max_rel_dcost"] < 1e-9
        assert c["seed_max_abs_dV"] is not None and c["seed_max_abs_dV"] < 1e-3


def test_qp_peers_agree_with_the_core(report: dict) -> None:
    q = report["raw"]["qp_peers"]
    assert q["core_failed"] == 0
    for k in ("quadprog", "proxsuite", "osqp"):
        assert q[k]["failed"] == 0, k
    # qdd of O(100) rad/s^2: active-set and proximal solvers to round-off, OSQP (ADMM,
    # polished) to its tolerance
    assert q["quadprog"]["max_abs_diff_vs_core"] < 1e-7
    assert q["proxsuite"]["max_abs_diff_vs_core"] < 1e-6
    assert q["osqp"]["max_abs_diff_vs_core"] < 1e-2


def test_replay_reproduces_the_recorded_run(report: dict) -> None:
    # the double build of the harness replays the closed loop the binding recorded
    assert report["tick"]["max_tau_diff_vs_recorded"] < 1e-6
    assert report["raw"]["core"]["double"]["replay"]["mpc_warm"]["n"] > 0


def test_montecarlo_newton_never_diverges(report: dict) -> None:
    m = report["montecarlo"]["newton"]
    assert m["diverged"] == 0
    assert m["ok_frac"] >= 0.995
