"""Generates the embedded peers' code (issue 14) under build/peers/gen/, at build time:

* OSQP 1.x ``codegen`` of the MPC QP (tools/peers/mpc_qp.py, sparse form), P = 10 and 20,
  vectors (q, l, u) as parameters, float and double: ``osqp_mpc<P>_<f|d>/``;
* OSQP ``codegen`` of the ID-QP (n = 3, m rows, dense pattern), matrices as parameters
  (every tick is a new QP), float and double: ``osqp_idqp_<f|d>/``;
* TinyMPC's code generator for the MPC in its form (mpc_qp.MpcQP.tiny), P = 10 and 20:
  ``tiny_mpc<P>/``, plus the copy used on the M4F (float, heap-free: see patch_tiny);
* ``peer_mpc_const.h``: the constants the C harnesses need per P (A_d, zeta, vmax, the
  TinyMPC coordinate change) and the ID-QP pattern's row count.

Every generator runs with its defaults (tolerances, iteration caps) except where a
comment says why not (TinyMPC's rho is tuned for it: TINY_RHO).

    python tools/peers/gen_peers.py --out build/peers/gen [--idqp-m M]
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from pathlib import Path
from unittest import mock

import numpy as np
import scipy.sparse as sp

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))
from mpc_qp import BIG, MpcQP  # noqa: E402

HORIZONS = (10, 20)
# TinyMPC's ADMM penalty. Its default is 1; on the recorded ticks (P = 20, host, double)
# a sweep gave mean iterations 31.4, 13.5, 6.1, 6.2, 15.5, 72, 245, 464, 760 for rho =
# 0.01, 0.03, 0.1, 0.3, 1, 10, 100, 1000, 5000, so the peer runs with its best, 0.1.
TINY_RHO = 0.1


def osqp_mpc(out: Path, P: int, use_float: bool) -> None:
    import osqp
    qp = MpcQP(P)
    H, A = qp.sparse
    q, l, u = qp.sparse_vectors([0.0, 0.0], [0.0, 0.0], float(qp.p.vmax[0]))
    s = osqp.OSQP()
    s.setup(P=sp.csc_matrix(np.triu(H)), q=q, A=sp.csc_matrix(A), l=l, u=u, verbose=False)
    tag = f"mpc{P}{'f' if use_float else 'd'}_"
    d = out / f"osqp_mpc{P}_{'f' if use_float else 'd'}"
    s.codegen(str(d), parameters="vectors", use_float=use_float, prefix=tag,
              extension_name=None, force_rewrite=True)


def dense_csc(M: np.ndarray, upper: bool = False) -> sp.csc_matrix:
    """CSC with every entry stored (upper triangle only if upper), zeros included, so
    that the pattern holds for any later values."""
    rows, cols, vals = [], [], []
    for j in range(M.shape[1]):
        for i in range(M.shape[0]):
            if upper and i > j:
                continue
            rows.append(i)
            cols.append(j)
            vals.append(M[i, j] if M[i, j] != 0 else 1e-12)
    return sp.csc_matrix((vals, (rows, cols)), shape=M.shape)


def osqp_idqp(out: Path, m: int, use_float: bool) -> None:
    import osqp
    # A well-posed QP of the right shape for set-up; each tick overwrites all values.
    G = np.eye(3)
    C = np.vstack([np.eye(3), np.ones((m - 3, 3))])
    s = osqp.OSQP()
    s.setup(P=dense_csc(G, upper=True), q=np.zeros(3), A=dense_csc(C), l=-np.ones(m),
            u=np.full(m, np.inf), verbose=False)
    tag = f"idqp{'f' if use_float else 'd'}_"
    d = out / f"osqp_idqp_{'f' if use_float else 'd'}"
    s.codegen(str(d), parameters="matrices", use_float=use_float, prefix=tag,
              extension_name=None, force_rewrite=True)


def tiny_cache(A, B, Q, R, rho: float) -> tuple[np.ndarray, ...]:
    """TinyMPC's infinite-horizon cache (as tinympc.TinyMPC.compute_cache_terms) with the
    full Q; the package's own routine takes Q's diagonal only."""
    Qr = Q + rho * np.eye(A.shape[0])
    Rr = np.diag(R) + rho * np.eye(B.shape[1])
    K = np.zeros((B.shape[1], A.shape[0]))
    Pm = Qr.copy()
    for _ in range(100000):
        K_prev = K
        K = np.linalg.solve(Rr + B.T @ Pm @ B, B.T @ Pm @ A)
        Pm = Qr + A.T @ Pm @ (A - B @ K)
        if np.max(np.abs(K - K_prev)) < 1e-12:
            break
    return K, Pm, np.linalg.inv(Rr + B.T @ Pm @ B), (A - B @ K).T


def tiny_mpc(out: Path, P: int) -> None:
    import tinympc
    qp = MpcQP(P)
    t = qp.tiny
    N = P + 1
    x_min, x_max = np.full((4, N), -BIG), np.full((4, N), BIG)
    x_min[2:, 1:] = -np.array(qp.p.vmax)[:, None]
    x_max[2:, 1:] = np.array(qp.p.vmax)[:, None]
    x_min[1, N - 1], x_max[1, N - 1] = -qp.zeta, qp.zeta
    s = tinympc.TinyMPC()
    # Q: only its diagonal reaches the generated workspace, where it multiplies the state
    # reference (zero here); the full Q is in the cache below.
    s.setup(t["A"], t["B"], np.diag(np.diag(t["Q"])), np.diag(t["R"]), N, rho=TINY_RHO,
            x_min=x_min, x_max=x_max, u_min=np.full(2, -BIG), u_max=np.full(2, BIG))
    K, Pm, Quu, AmBKt = tiny_cache(t["A"], t["B"], t["Q"], t["R"], TINY_RHO)
    s._solver.set_cache_terms(np.asfortranarray(K), np.asfortranarray(Pm),
                              np.asfortranarray(Quu), np.asfortranarray(AmBKt), 0)
    d = out / f"tiny_mpc{P}"
    if d.exists():
        shutil.rmtree(d)
    d.mkdir(parents=True)
    # codegen() ends by building a Python module of the generated code; we need the C++
    # only, so that build step is skipped.
    with mock.patch.object(subprocess, "check_call", lambda *a, **k: 0):
        s.codegen(str(d))
    for f in ("bindings.cpp", "CMakeLists.txt", "setup.py"):
        (d / f).unlink(missing_ok=True)
    patch_tiny(d)


def patch_tiny(d: Path) -> None:
    """Makes the generated TinyMPC buildable without stdio and, on request, without a heap:

    * types.hpp: tinytype follows -DPEER_TINY_FLOAT (generated: double); with
      -DPEER_TINY_MAXR=R -DPEER_TINY_MAXC=C every Eigen matrix is dynamic-sized with fixed
      maximum storage (Eigen's MaxRows/MaxCols), so no Eigen object ever allocates;
    * admm.cpp: the "Solver converged" std::cout line and <iostream> are removed (every
      solve printed; no stdio in a control loop); rho_benchmark.cpp: its unused <iostream>.
    Nothing else of the solver changes."""
    ty = d / "tinympc" / "types.hpp"
    s = ty.read_text()
    s = s.replace("typedef double tinytype;", """#ifdef PEER_TINY_FLOAT
    typedef float tinytype;
#else
    typedef double tinytype;
#endif""")
    s = s.replace("typedef Matrix<tinytype, Dynamic, Dynamic> tinyMatrix;", """#ifdef PEER_TINY_MAXR
    typedef Matrix<tinytype, Dynamic, Dynamic, ColMajor, PEER_TINY_MAXR, PEER_TINY_MAXC> tinyMatrix;
#else
    typedef Matrix<tinytype, Dynamic, Dynamic> tinyMatrix;
#endif""")
    s = s.replace("typedef Matrix<tinytype, Dynamic, 1> tinyVector;", """#ifdef PEER_TINY_MAXR
    typedef Matrix<tinytype, Dynamic, 1, ColMajor, PEER_TINY_MAXR, 1> tinyVector;
#else
    typedef Matrix<tinytype, Dynamic, 1> tinyVector;
#endif""")
    if "PEER_TINY_FLOAT" not in s or "PEER_TINY_MAXR" not in s:
        raise SystemExit("patch_tiny: types.hpp is not as expected")
    ty.write_text(s)
    ad = d / "tinympc" / "admm.cpp"
    a = ad.read_text()
    a2 = re.sub(r"^\s*std::cout << \"Solver converged.*$", "", a, flags=re.M)
    a2 = a2.replace("#include <iostream>\n", "")
    if a2 == a or "std::cout" in a2:
        raise SystemExit("patch_tiny: admm.cpp is not as expected")
    ad.write_text(a2)
    rb = d / "tinympc" / "rho_benchmark.cpp"  # includes <iostream> but prints nothing
    r = rb.read_text()
    if "#include <iostream>\n" not in r:
        raise SystemExit("patch_tiny: rho_benchmark.cpp is not as expected")
    rb.write_text(r.replace("#include <iostream>\n", ""))


def const_header(out: Path, idqp_m: int) -> None:
    lines = ["/* Generated by tools/peers/gen_peers.py: constants of the MPC QP (mpc_qp.py) at",
             " * z = 0.9 m, per horizon. Do not edit. */",
             "#ifndef PEER_MPC_CONST_H", "#define PEER_MPC_CONST_H"]
    for P in HORIZONS:
        qp = MpcQP(P)
        A_d, B_d = qp.p.AB_d
        T = qp.tiny["T"]
        vals = {"AD": A_d.ravel(), "BD": B_d.ravel(), "CP": qp.p.c}
        lines.append(f"/* P = {P} */")
        for k, v in vals.items():
            lines.append(f"#define PEER_P{P}_{k} {{ " + ", ".join(f"{x:.17g}" for x in v) + " }")
        lines.append(f"#define PEER_P{P}_ZETA {qp.zeta:.17g}")
        lines.append(f"#define PEER_P{P}_VMAX_UA {qp.vmax_ua:.17g}")
        lines.append(f"#define PEER_P{P}_VMAX_LC {float(qp.p.vmax[0]):.17g}")
        lines.append(f"#define PEER_P{P}_TY {T[1, 0]:.17g} /* y = TY x_c + L */")
    lines.append(f"#define PEER_BIG {BIG:.17g}")
    lines.append(f"#define PEER_IDQP_M {idqp_m} /* rows of the generated OSQP ID-QP pattern */")
    lines.append("#define PEER_WD { " + ", ".join(f"{x:.17g}" for x in MpcQP(20).p.W_delta) + " }")
    lines += ["#endif", ""]
    (out / "peer_mpc_const.h").write_text("\n".join(lines))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--idqp-m", type=int, default=20, help="ID-QP rows (the largest m)")
    a = ap.parse_args(argv)
    a.out.mkdir(parents=True, exist_ok=True)
    for P in HORIZONS:
        for f in (True, False):
            osqp_mpc(a.out, P, f)
        tiny_mpc(a.out, P)
    for f in (True, False):
        osqp_idqp(a.out, a.idqp_m, f)
    const_header(a.out, a.idqp_m)
    (a.out / ".done").write_text("ok\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
