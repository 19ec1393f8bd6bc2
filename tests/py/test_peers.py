"""Embedded peers (issue 14; tools/peers, mk/peers.mk): the generated peer code builds for
the host and the M4F and runs there, a few problems agree with the exact QP reference, and
the ratios are measured (their direction is not asserted: that is the benchmark's job).

`make test-peers` runs the quick pipeline first (build/peers/data-quick) and points
PEERS_QUICK at it; run alone, this module runs that make target itself."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "peers"))
sys.path.insert(0, str(ROOT))

import mpc_qp  # noqa: E402
import run_peers  # noqa: E402

QUICK = Path(os.environ.get("PEERS_QUICK", ROOT / "build" / "peers" / "data-quick"))


@pytest.fixture(scope="module")
def rep() -> dict:
    if "PEERS_QUICK" not in os.environ:
        subprocess.run(["make", "--no-print-directory", str(QUICK / "peers.json")], cwd=ROOT,
                       check=True)
    return json.loads((QUICK / "peers.json").read_text())


def test_sparse_and_condensed_forms_agree():
    """The OSQP (sparse) and reference (condensed) statements are one QP: OSQP at tight
    tolerance on the sparse form gives the quadprog solution of the condensed form."""
    import osqp
    import scipy.sparse as sp
    rng = np.random.default_rng(3)
    for P in (10, 20):
        qp = mpc_qp.MpcQP(P)
        H, A = qp.sparse
        for _ in range(3):
            s0 = np.array([rng.uniform(-0.03, 0.03), rng.uniform(-3, 3)])
            vp = np.array([rng.uniform(-0.3, 0.3), rng.uniform(-30, 30)])
            ref = qp.reference(s0, vp, 0.4)
            assert ref is not None
            q, lo, up = qp.sparse_vectors(s0, vp, 0.4)
            o = osqp.OSQP()
            o.setup(P=sp.csc_matrix(np.triu(H)), q=q, A=sp.csc_matrix(A), l=lo, u=up,
                    eps_abs=1e-10, eps_rel=1e-10, polishing=True, max_iter=100000,
                    verbose=False)
            x = o.solve().x
            assert np.max(np.abs(x[:2 * P] - ref)) < 1e-4
            # the terminal capture condition and the boxes hold at the reference
            S = qp.condensed[1] @ s0 + qp.condensed[2] @ ref
            assert abs(qp.p.c @ S[-2:]) <= qp.zeta * (1 + 1e-9)
            assert np.all(np.abs(ref.reshape(P, 2)) <= np.array([0.4, qp.vmax_ua]) + 1e-9)


def test_tiny_form_is_the_same_dynamics():
    """TinyMPC's state [x_c, y, v_prev] with input dv reproduces the ALIP rollout."""
    qp = mpc_qp.MpcQP(10)
    t = qp.tiny
    A_d, B_d = qp.p.AB_d
    rng = np.random.default_rng(4)
    s, vp = np.array([0.01, -1.0]), np.zeros(2)
    x = np.concatenate([t["T"] @ s, vp])
    for _ in range(10):
        v = rng.uniform(-1, 1, 2) * [0.4, 30]
        s = A_d @ s + B_d @ v
        x = t["A"] @ x + t["B"] @ (v - x[2:])
        assert np.allclose(x[:2], t["T"] @ s, atol=1e-9) and np.allclose(x[2:], v)


def test_generated_code_built_and_ran(rep):
    """Every solver's host binary and M4F image exist and ran every problem."""
    for P in (10, 20):
        g = rep["mpc"][f"P{P}"]
        for n in ("core", "tinympc", "osqp"):
            assert g[n]["m4f_solves"] == g["problems"]["m4f_ticks"] > 0
            assert g[n]["m4f_median_insns"] > 0 and g[n]["text_bytes"] > 0
            assert g[n]["compared"] > 0
    for n in ("core", "daqp", "osqp"):
        assert rep["idqp"][n]["m4f_solves"] == rep["idqp"]["problems"]["m4f_qps"] > 0


def test_agreement_with_reference(rep):
    """Solutions against the exact QP references (quadprog, double). The ID-QP solvers
    are exact methods (ours and DAQP: active set), OSQP stops at its default 1e-3
    tolerances; on the MPC QP, OSQP's generated code must land near the exact solution
    (inputs up to 39 N m)."""
    q = rep["idqp"]
    assert q["core"]["max_solution_diff"] < 1e-6
    assert q["daqp"]["max_solution_diff"] < 1e-6
    assert q["core"]["solved_frac"] == 1.0 and q["daqp"]["solved_frac"] == 1.0
    # float32 on the M4F: the same answers to single-precision round-off (x in rad/s^2)
    assert q["core"]["max_solution_diff_m4f"] < 1e-2
    assert q["daqp"]["max_solution_diff_m4f"] < 1e-2
    for P in (10, 20):
        o = rep["mpc"][f"P{P}"]["osqp"]
        assert o["solved_frac"] > 0.99
        assert o["max_v0_diff"] < 0.5
        # its float32 build on the M4F (the transient ticks) lands about as near
        assert o["max_solution_diff_m4f"] < 2 * o["max_solution_diff"] + 0.5
        assert np.isfinite(rep["mpc"][f"P{P}"]["tinympc"]["max_solution_diff"])


def test_heap(rep):
    """Heap use counted by the allocator wrappers (exact counts): the M4F builds of ours,
    OSQP's generated code and the heap-free TinyMPC build allocate nothing; DAQP
    allocates at set-up only."""
    for P in (10, 20):
        for n in ("core", "osqp", "tinympc"):
            e = rep["mpc"][f"P{P}"][n]
            assert e["m4f_heap_allocs_init"] == 0 and e["m4f_heap_allocs_per_solve"] == 0
    assert rep["idqp"]["core"]["m4f_heap_allocs_per_solve"] == 0
    assert rep["idqp"]["daqp"]["m4f_heap_allocs_init"] > 0
    assert rep["idqp"]["daqp"]["m4f_heap_allocs_per_solve"] == 0


def test_ratios_measured(rep):
    """Each ratio is the peer's measured figure over ours from the same run."""
    for key, group, peers in (("mpc.P20", rep["mpc"]["P20"], ("tinympc", "osqp")),
                              ("mpc.P10", rep["mpc"]["P10"], ("tinympc", "osqp")),
                              ("idqp", rep["idqp"], ("daqp", "osqp"))):
        for pe in peers:
            r = rep["ratios"][key][pe]
            for f in run_peers.FIELDS:
                assert r[f] == pytest.approx(group[pe][f] / group["core"][f])
