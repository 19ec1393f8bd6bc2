"""Input corpus for the WCET replay (`make wcet`, SPEC section 10).

Runs the controller (host double build, sim_bridge.core.Controller) in closed loop with
MuJoCo at 1 kHz and records, in windows around the hardest moments (starts, pushes,
height steps, an infeasible start), every controller input of each tick.

The controller is stateful, so a window is replayed contiguously from its first tick,
starting from bc_ctrl_init (a cold start: that first tick is itself a hard case). Each
window has enough ticks before its event (> the 50-tick ring of applied inputs) for the
warm start to be realistic when the event comes. The reference torques of the agreement
check are those of a fresh host double controller replaying the same window inputs (open
loop), i.e. exactly what the Cortex-M images compute, in double precision.

Outputs (into --out):
  corpus.h     the inputs as a generated C header (real_t literals), for the replay image
  corpus.json  the labels (scenario, window, time per tick), the host double torques and,
               for reference, those of the host float build

Deterministic: fixed seeds; the push impulses come from a deterministic ladder search
(the largest impulse on a 1 N s grid from which the closed loop still recovers).

Usage: python tools/wcet/record_corpus.py --out build/wcet [--quick]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path

import mujoco
import numpy as np

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT))
from sim_bridge.core import Controller, stance  # noqa: E402

DT = 1e-3
PUSH_S = 0.02            # push duration (s)
TH_REF = math.pi / 2
MPC_F_RELAXED = 1        # BC_MPC_F_RELAXED
MODE_BALANCE, MODE_FAULT = 2, 3
ULP_REPLICAS = 3          # float32 rounding envelope: replicas with the angles 1 ulp off


@dataclass
class Run:
    """One closed-loop simulation and the windows recorded from it."""
    scenario: str
    q0: np.ndarray
    qd0: np.ndarray
    duration_s: float
    windows: list[tuple[float, float]]           # [t0, t1) in s
    h_ref: list[tuple[float, float]] = field(default_factory=lambda: [(0.0, 0.9)])
    push: tuple[float, float] | None = None       # (time s, impulse N s), +x forward


@dataclass
class Tick:
    seq: int
    t_us: int
    q: list[float]
    qd: list[float]
    h_ref: float
    th_ref: float
    enable: int


@dataclass
class Window:
    scenario: str
    t0_s: float
    ticks: list[Tick]
    host_tau: list[list[float]] = field(default_factory=list)
    host_tau_float: list[list[float]] = field(default_factory=list)
    host_tau_float_env: list[list[float]] = field(default_factory=list)
    host_iters: list[int] = field(default_factory=list)
    host_mode: list[int] = field(default_factory=list)
    host_mpc_flags: list[int] = field(default_factory=list)


class Sim:
    """MuJoCo model of models/tpm.xml (qpos = q) with a torso push."""

    def __init__(self) -> None:
        self.m = mujoco.MjModel.from_xml_path(str(ROOT / "models" / "tpm.xml"))
        self.d = mujoco.MjData(self.m)
        self.torso = mujoco.mj_name2id(self.m, mujoco.mjtObj.mjOBJ_BODY, "torso")

    def run(self, r: Run) -> tuple[list[Tick], dict]:
        """Closed loop; returns every tick's input and a summary of the outcome."""
        m, d = self.m, self.d
        mujoco.mj_resetData(m, d)
        d.qpos[:] = r.q0
        d.qvel[:] = r.qd0
        c = Controller("double")
        ticks: list[Tick] = []
        flags0 = 0
        mode = 0
        n = int(round(r.duration_s / DT))
        for k in range(n):
            t = k * DT
            h = [hv for ts, hv in r.h_ref if t >= ts - 1e-9][-1]
            tk = Tick(k + 1, k * 1000, [float(x) for x in d.qpos], [float(x) for x in d.qvel],
                      float(h), TH_REF, 1)
            ticks.append(tk)
            o = Controller.unpack(c.step(tk.seq, tk.t_us, d.qpos, d.qvel, h, TH_REF, True))
            if k == 0:
                flags0 = o["mpc_flags"]
            mode = o["mode"]
            d.ctrl[:] = o["tau"]
            d.xfrc_applied[:] = 0.0
            if r.push and r.push[0] - 1e-9 <= t < r.push[0] + PUSH_S - 1e-9:
                d.xfrc_applied[self.torso, 0] = r.push[1] / PUSH_S
            mujoco.mj_step(m, d)
        q_err = float(np.max(np.abs(d.qpos - stance(h))))
        return ticks, dict(final_mode=mode, q_err_final=q_err, first_mpc_flags=flags0)


def recovers(sim: Sim, q_nom: np.ndarray, impulse: float, t_push: float) -> bool:
    r = Run("probe", q_nom, np.zeros(3), t_push + 2.5, [], push=(t_push, impulse))
    _, info = sim.run(r)
    return info["final_mode"] == MODE_BALANCE and info["q_err_final"] < 0.02


def push_limit(sim: Sim, q_nom: np.ndarray, sign: int, t_push: float, j_max: int = 60) -> int:
    """Largest impulse on a 1 N s grid from which the loop recovers (ladder from 1)."""
    best = 0
    for j in range(1, j_max + 1):
        if not recovers(sim, q_nom, sign * float(j), t_push):
            break
        best = j
    return best


def replay_host(w: Window) -> None:
    """Fresh host controllers over the window's inputs: the reference torques (double),
    those of the host float build (to tell precision from target effects), and the
    rounding envelope of the host float build: per tick and joint, the largest torque
    change of ULP_REPLICAS replicas whose joint angles and velocities are one float32 ulp
    off (+1, -1, and a fixed pseudo-random sign per tick and joint). That is how far
    float32 rounding alone moves the closed-loop controller's torques, ticks of state
    included. The velocities count: the target rounds them as well, and every velocity
    term (damping, the joint-limit rows' qd T) moves with them."""
    c, cf = Controller("double"), Controller("float")
    reps = [Controller("float") for _ in range(ULP_REPLICAS)]
    rng = np.random.default_rng(12345)
    for tk in w.ticks:
        args = (tk.seq, tk.t_us, np.array(tk.q), np.array(tk.qd), tk.h_ref, tk.th_ref,
                bool(tk.enable))
        o = Controller.unpack(c.step(*args))
        w.host_tau.append([float(x) for x in o["tau"]])
        tf = np.array(Controller.unpack(cf.step(*args))["tau"], dtype=float)
        w.host_tau_float.append([float(x) for x in tf])
        q32 = np.array(tk.q, dtype=np.float32)
        qd32 = np.array(tk.qd, dtype=np.float32)
        signs = (np.ones(3), -np.ones(3), rng.choice([-1.0, 1.0], 3))
        env = np.zeros(3)
        for rep, sg in zip(reps, signs):
            q_ulp = np.nextafter(q32, (sg * np.inf).astype(np.float32)).astype(float)
            qd_ulp = np.nextafter(qd32, (sg * np.inf).astype(np.float32)).astype(float)
            tu = Controller.unpack(rep.step(args[0], args[1], q_ulp, qd_ulp, *args[4:]))["tau"]
            env = np.maximum(env, np.abs(np.array(tu, dtype=float) - tf))
        w.host_tau_float_env.append([float(x) for x in env])
        w.host_iters.append(o["mpc_iters"])
        w.host_mode.append(o["mode"])
        w.host_mpc_flags.append(o["mpc_flags"])


def scenarios(sim: Sim, quick: bool) -> tuple[list[Run], dict]:
    """The runs and their windows. quick: about 200 ticks for the pipeline test."""
    q_nom = stance(0.9)
    meta: dict = {}
    runs: list[Run] = []

    def rist(name: str, seed: int, dq: float, dqd: float, win: tuple[float, float]) -> Run:
        rng = np.random.default_rng(seed)
        q0 = q_nom + rng.uniform(-dq, dq, 3)
        qd0 = rng.uniform(-dqd, dqd, 3)
        return Run(f"{name}_s{seed}", q0, qd0, win[1] + 0.05, [win])

    t_push, pre, post = 0.3, 0.055, 0.2
    if quick:
        runs.append(rist("rist", 1, 0.1, 0.1, (0.0, 0.1)))
        runs.append(Run("push_+5", q_nom, np.zeros(3), t_push + post,
                        [(t_push - 0.05, t_push + 0.05)], push=(t_push, 5.0)))
        return runs, meta
    for seed in (1, 2, 3):
        runs.append(rist("rist", seed, 0.1, 0.1, (0.0, 0.35)))
    for seed in (1, 2):
        runs.append(rist("ristwide", seed, 0.3, 0.5, (0.0, 0.4)))
    # HVT (tests/scenarios/hvt.toml): 0.90 m, 0.80 m at 5 s, 1.00 m at 20 s. Started at
    # the nominal stance, not with the RIST perturbation: the windows are about the
    # height steps, and the loop must still be balancing when they come.
    runs.append(Run("hvt", q_nom, np.zeros(3), 20.3, [(4.945, 5.25), (19.945, 20.25)],
                    h_ref=[(0.0, 0.9), (5.0, 0.8), (20.0, 1.0)]))
    limits = {}
    for sign, tag in ((1, "+"), (-1, "-")):
        jl = push_limit(sim, q_nom, sign, t_push)
        limits[tag] = jl
        levels = sorted({max(1, round(jl / 3)), max(1, round(2 * jl / 3)), max(1, jl)})
        for j in levels:
            runs.append(Run(f"push_{tag}{j}", q_nom, np.zeros(3), t_push + post + 0.05,
                            [(t_push - pre, t_push + post)], push=(t_push, sign * float(j))))
    meta["push_limit_ns"] = limits
    # Infeasible start: ankle velocity such that the capture point is far beyond the
    # capture bound (the first MPC solve must report the relaxed barrier).
    for sign, tag in ((1, "+"), (-1, "-")):
        runs.append(Run(f"infeasible_{tag}", q_nom, np.array([sign * 1.0, 0.0, 0.0]), 0.25,
                        [(0.0, 0.2)]))
    return runs, meta


def build(quick: bool) -> tuple[list[Window], dict]:
    sim = Sim()
    runs, meta = scenarios(sim, quick)
    windows: list[Window] = []
    meta["runs"] = {}
    for r in runs:
        ticks, info = sim.run(r)
        meta["runs"][r.scenario] = info
        if r.scenario.startswith("infeasible") and not info["first_mpc_flags"] & MPC_F_RELAXED:
            raise RuntimeError(f"{r.scenario}: start is not beyond the capture bound")
        for t0, t1 in r.windows:
            k0, k1 = int(round(t0 / DT)), int(round(t1 / DT))
            w = Window(r.scenario, k0 * DT, ticks[k0:k1])
            replay_host(w)
            windows.append(w)
    return windows, meta


def _lit(x: float) -> str:
    return f"BC_R({x:.17e})"


def write_header(windows: list[Window], path: Path) -> None:
    ticks = [t for w in windows for t in w.ticks]
    starts, lens, s = [], [], 0
    for w in windows:
        starts.append(s)
        lens.append(len(w.ticks))
        s += len(w.ticks)
    lines = [
        "/* Generated by tools/wcet/record_corpus.py: WCET replay corpus. Do not edit. */",
        "#ifndef BC_WCET_CORPUS_H", "#define BC_WCET_CORPUS_H",
        "#include <stdint.h>", '#include "bc_types.h"',
        f"#define BC_WCET_N_TICKS {len(ticks)}", f"#define BC_WCET_N_WINDOWS {len(windows)}",
        "static const uint32_t bc_wcet_win_start[BC_WCET_N_WINDOWS] = {"
        + ", ".join(map(str, starts)) + "};",
        "static const uint32_t bc_wcet_win_len[BC_WCET_N_WINDOWS] = {"
        + ", ".join(map(str, lens)) + "};",
        "typedef struct { uint32_t seq, t_us; real_t q[3], qd[3], h_ref, th_ref; int enable; }"
        " bc_wcet_tick_t;",
        "static const bc_wcet_tick_t bc_wcet_ticks[BC_WCET_N_TICKS] = {",
    ]
    for t in ticks:
        lines.append("  {%du, %du, {%s}, {%s}, %s, %s, %d}," % (
            t.seq, t.t_us, ", ".join(map(_lit, t.q)), ", ".join(map(_lit, t.qd)),
            _lit(t.h_ref), _lit(t.th_ref), t.enable))
    lines += ["};", "#endif", ""]
    path.write_text("\n".join(lines))


def write_json(windows: list[Window], meta: dict, path: Path) -> None:
    labels, tau, tau_f, tau_u, iters, wins = [], [], [], [], [], []
    for i, w in enumerate(windows):
        wins.append(dict(scenario=w.scenario, t0_s=w.t0_s, n=len(w.ticks)))
        for k, t in enumerate(w.ticks):
            labels.append(dict(scenario=w.scenario, window=i, t_s=round(t.t_us * 1e-6, 6)))
            tau.append(w.host_tau[k])
            tau_f.append(w.host_tau_float[k])
            tau_u.append(w.host_tau_float_env[k])
            iters.append(w.host_iters[k])
    path.write_text(json.dumps(dict(windows=wins, labels=labels, host_tau=tau,
                                    host_tau_float=tau_f, host_tau_float_env=tau_u,
                                    host_iters=iters, meta=meta)))


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--out", type=Path, required=True)
    ap.add_argument("--quick", action="store_true", help="about 200 ticks (pipeline test)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    windows, meta = build(args.quick)
    write_header(windows, args.out / "corpus.h")
    write_json(windows, meta, args.out / "corpus.json")
    n = sum(len(w.ticks) for w in windows)
    print(f"corpus: {n} ticks in {len(windows)} windows -> {args.out / 'corpus.h'}")
    if "push_limit_ns" in meta:
        print(f"corpus: push recovery limit (1 N s grid): {meta['push_limit_ns']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
