"""models/tpm.xml: Python mujoco 2.3.7 against the MuJoCo 2.2.2 C API, and the keyframe.

The C side is tests/mj222/step_tpm.c (built by `make mj222`, or here if missing); the
torque law below repeats it operation for operation.
"""
from __future__ import annotations

import math
import os
import shutil
import subprocess
from pathlib import Path

import mujoco
import numpy as np
import pytest

from sim_bridge.plant import MODEL_PATH, NOMINAL_Q

REPO = Path(__file__).resolve().parents[2]
KP = (400.0, 300.0, 300.0)
KD = (40.0, 30.0, 30.0)
AMP = (0.05, -0.1, 0.08)
NSTEP = 2000


def _tri(t: float) -> float:
    f = t - math.floor(t)
    return 4.0 * abs(f - 0.5) - 1.0


def run_python(law: str, x0: list[float]) -> np.ndarray:
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    d = mujoco.MjData(m)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "nominal")
    qnom = m.key_qpos[key]
    d.qpos[:] = x0[:3]
    d.qvel[:] = x0[3:]
    rows = []
    for k in range(NSTEP):
        mujoco.mj_forward(m, d)
        for i in range(3):
            u = 0.0
            if law == "pd":
                qref = float(qnom[i]) + AMP[i] * _tri(d.time)
                u = float(d.qfrc_bias[i]) + KP[i] * (qref - float(d.qpos[i])) \
                    - KD[i] * float(d.qvel[i])
                u = min(max(u, -250.0), 250.0)
            d.ctrl[i] = u
        mujoco.mj_step(m, d)
        rows.append([k + 1, d.time, *d.qpos, *d.qvel])
    return np.array(rows)


@pytest.fixture(scope="module")
def step_tpm(tmp_path_factory) -> Path:
    exe = Path(os.environ.get("STEP_TPM", REPO / "build" / "mj222" / "step_tpm"))
    if exe.exists():
        return exe
    if not Path("/usr/include/mujoco/mujoco.h").exists() or shutil.which("gcc") is None:
        pytest.skip("MuJoCo 2.2.2 C headers or gcc not available")
    exe = tmp_path_factory.mktemp("mj222") / "step_tpm"
    subprocess.run(["gcc", "-std=c99", "-O2", "-ffp-contract=off",
                    str(REPO / "tests" / "mj222" / "step_tpm.c"), "-o", str(exe),
                    "-lmujoco", "-lm"], check=True)
    return exe


CASES = [
    ("pd", [*(NOMINAL_Q + [0.1, -0.08, 0.05]), 0.1, -0.1, 0.05]),
    ("pd", [1.0, 1.2, -0.8, 0.3, 0.0, -0.4]),
    ("zero", [*NOMINAL_Q, 0.0, 0.0, 0.0]),       # collapses into the joint limits
]


@pytest.mark.parametrize("law,x0", CASES)
def test_python_matches_c_222(step_tpm: Path, law: str, x0: list[float]) -> None:
    args = [str(step_tpm), str(MODEL_PATH), law] + [repr(float(v)) for v in x0]
    out = subprocess.run(args, check=True, capture_output=True, text=True).stdout
    c = np.loadtxt(out.splitlines())
    py = run_python(law, list(map(float, x0)))
    assert c.shape == py.shape == (NSTEP, 8)
    err = np.max(np.abs(c - py))
    assert err <= 1e-9, f"max |C 2.2.2 - Python| = {err:.3g}"


def test_state_from_stdin(step_tpm: Path) -> None:
    x0 = "0.9381 1.3837 -0.7509 0 0 0\n"
    a = subprocess.run([str(step_tpm), str(MODEL_PATH), "pd"], input=x0, check=True,
                       capture_output=True, text=True).stdout.splitlines()
    b = subprocess.run([str(step_tpm), str(MODEL_PATH), "pd", *x0.split()], check=True,
                       capture_output=True, text=True).stdout.splitlines()
    assert a == b and len(a) == NSTEP


def test_zero_law_reaches_a_limit() -> None:
    """The 'zero' case really exercises the limit constraints."""
    py = run_python("zero", [*NOMINAL_Q, 0.0, 0.0, 0.0])
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    q = py[:, 2:5]
    assert np.any((q < m.jnt_range[:, 0] + 1e-3) | (q > m.jnt_range[:, 1] - 1e-3))


def test_model_structure() -> None:
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    assert (m.nq, m.nv, m.nu) == (3, 3, 3)
    assert m.opt.timestep == 0.001
    assert m.opt.integrator == mujoco.mjtIntegrator.mjINT_RK4
    np.testing.assert_allclose(m.opt.gravity, [0, 0, -9.81])
    np.testing.assert_allclose(m.body_mass[1:], [5, 5, 30])
    np.testing.assert_allclose(m.body_inertia[1:], 1e-6)
    np.testing.assert_allclose(m.jnt_axis, [[0, -1, 0]] * 3)
    np.testing.assert_allclose(m.jnt_range, [[0.2, 1.8], [0.2, 2.6], [-2.0, 0.6]])
    assert all(m.jnt_limited)
    np.testing.assert_allclose(m.dof_damping, 0)
    np.testing.assert_allclose(m.dof_armature, 0)
    np.testing.assert_allclose(m.actuator_gear[:, 0], 1)
    np.testing.assert_allclose(m.actuator_ctrlrange, [[-250, 250]] * 3)
    assert all(m.actuator_ctrllimited)
    assert np.all(m.geom_contype == 0) and np.all(m.geom_conaffinity == 0)
    foot = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_GEOM, "foot")
    np.testing.assert_allclose(m.geom_size[foot][0], 0.1)
    for s in ("shank_com", "thigh_com", "torso_com"):
        assert mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s) >= 0
    d = mujoco.MjData(m)
    d.qpos[:] = [0.3, 0.4, 0.5]
    mujoco.mj_forward(m, d)
    for b, s in ((1, "shank_com"), (2, "thigh_com"), (3, "torso_com")):
        sid = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_SITE, s)
        np.testing.assert_allclose(d.site_xpos[sid], d.xipos[b], atol=1e-15)


def test_positive_torque_is_ccw() -> None:
    """STYLEGUIDE: qpos is the CCW angle; link 1 at q1 points at (cos q1, sin q1)."""
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    d = mujoco.MjData(m)
    d.qpos[:] = [0.7, 0.5, -0.3]
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.xpos[2], [0.5 * math.cos(0.7), 0, 0.5 * math.sin(0.7)],
                               atol=1e-15)
    th2 = 1.2
    np.testing.assert_allclose(d.xpos[3] - d.xpos[2],
                               [0.5 * math.cos(th2), 0, 0.5 * math.sin(th2)], atol=1e-15)


def test_nominal_keyframe() -> None:
    m = mujoco.MjModel.from_xml_path(str(MODEL_PATH))
    d = mujoco.MjData(m)
    key = mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_KEY, "nominal")
    mujoco.mj_resetDataKeyframe(m, d, key)
    mujoco.mj_forward(m, d)
    np.testing.assert_allclose(d.qpos, [0.9381, 1.3837, -0.7509], atol=1e-4)
    np.testing.assert_allclose(d.qpos, NOMINAL_Q, atol=1e-15)
    c = d.subtree_com[1]
    assert abs(c[0]) < 1e-3 and abs(c[2] - 0.9) < 1e-3
    assert abs(c[0]) < 1e-12 and abs(c[2] - 0.9) < 1e-12    # solved to round-off
    assert abs(d.qpos.sum() - math.pi / 2) < 1e-12
    # knee ahead of the ankle: not the mirror posture, which the limits exclude
    assert d.xpos[2][0] > 0
    mirror = [d.qpos[0] + d.qpos[1], -d.qpos[1]]     # shank and thigh swap elevations
    assert not (m.jnt_range[0, 0] <= mirror[0] <= m.jnt_range[0, 1]
                and m.jnt_range[1, 0] <= mirror[1] <= m.jnt_range[1, 1])
