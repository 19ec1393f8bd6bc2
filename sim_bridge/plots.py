"""Plots of one run, from its saved run.npz only (matplotlib, Agg backend).

Like the seed's figures 5.4-5.12: joint torques, joint states, ALIP tracking (x_c and L_c,
planned against actual), COM height with its error, torso angle, MPC solve time and
iterations per tick.  `plot_run(npz, out_dir)` writes one PNG per figure and returns the
paths.  Array names: see sim_bridge.plant.
"""
from __future__ import annotations

from pathlib import Path
from typing import Mapping

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

JOINTS = ("ankle", "knee", "hip")


def _load(run: str | Path | Mapping[str, np.ndarray]) -> dict[str, np.ndarray]:
    if isinstance(run, (str, Path)):
        with np.load(run, allow_pickle=False) as z:
            return {k: z[k] for k in z.files}
    return dict(run)


def _save(fig: plt.Figure, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def _pushes(ax: plt.Axes, r: Mapping[str, np.ndarray]) -> None:
    if "push_force" in r and np.any(r["push_force"] != 0):
        t = r["t"][r["push_force"] != 0]
        ax.axvspan(t[0], t[-1] + float(r.get("dt", 1e-3)), color="r", alpha=0.2, lw=0)


def plot_run(run: str | Path | Mapping[str, np.ndarray], out_dir: str | Path,
             prefix: str = "") -> list[Path]:
    r = _load(run)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    t = r["t"]
    paths: list[Path] = []

    fig, ax = plt.subplots(figsize=(8, 4))
    for i, n in enumerate(JOINTS):
        ax.plot(t, r["tau"][:, i], lw=0.8, label=n)
    _pushes(ax, r)
    ax.set(xlabel="t (s)", ylabel="torque (N m)", title="Joint torques")
    ax.legend(loc="best")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / f"{prefix}torques.png"))

    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    for i, n in enumerate(JOINTS):
        axs[0].plot(t, r["q"][:, i], lw=0.8, label=n)
        axs[1].plot(t, r["qd"][:, i], lw=0.8, label=n)
    axs[0].set(ylabel="q (rad)", title="Joint states")
    axs[1].set(xlabel="t (s)", ylabel="qd (rad/s)")
    for a in axs:
        a.legend(loc="best")
        a.grid(alpha=0.3)
        _pushes(a, r)
    paths.append(_save(fig, out / f"{prefix}joint_states.png"))

    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axs[0].plot(t, r["com"][:, 0] * 1e3, lw=0.8, label="x_c (plant)")
    if "alip" in r:
        axs[0].plot(t, r["alip"][:, 0] * 1e3, "--", lw=0.8, label="x_c (controller)")
    axs[0].axhline(0, color="k", lw=0.5)
    axs[0].set(ylabel="x_c (mm)", title="ALIP tracking")
    axs[1].plot(t, r["lc_plant"], lw=0.8, label="L_c actual (plant)")
    if "plan" in r:
        axs[1].plot(t, r["plan"][:, 0], "--", lw=0.8, label="L_c planned (MPC)")
    axs[1].set(xlabel="t (s)", ylabel="L_c (kg m^2/s)")
    for a in axs:
        a.legend(loc="best")
        a.grid(alpha=0.3)
        _pushes(a, r)
    paths.append(_save(fig, out / f"{prefix}alip.png"))

    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axs[0].plot(t, r["com"][:, 1], lw=0.8, label="h")
    axs[0].plot(t, r["h_ref"], "k--", lw=0.8, label="h_ref")
    axs[0].set(ylabel="COM height (m)", title="COM height")
    axs[1].plot(t, (r["com"][:, 1] - r["h_ref"]) * 1e3, lw=0.8)
    for y in (-5, 5):
        axs[1].axhline(y, color="r", lw=0.5, ls=":")
    axs[1].set(xlabel="t (s)", ylabel="h - h_ref (mm)")
    for a in axs:
        a.grid(alpha=0.3)
    axs[0].legend(loc="best")
    paths.append(_save(fig, out / f"{prefix}height.png"))

    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, r["torso"] - r["torso_ref"], lw=0.8)
    for y in (-0.01, 0.01):
        ax.axhline(y, color="r", lw=0.5, ls=":")
    _pushes(ax, r)
    ax.set(xlabel="t (s)", ylabel="torso - ref (rad)", title="Torso angle error")
    ax.grid(alpha=0.3)
    paths.append(_save(fig, out / f"{prefix}torso.png"))

    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    if "solve_us" in r:
        axs[0].plot(t, r["solve_us"], ".", ms=1)
    axs[0].set(ylabel="step time (us)", title="Controller compute per tick")
    if "mpc_iters" in r:
        axs[1].plot(t, r["mpc_iters"], ".", ms=1)
    axs[1].set(xlabel="t (s)", ylabel="MPC iterations")
    for a in axs:
        a.grid(alpha=0.3)
    paths.append(_save(fig, out / f"{prefix}mpc.png"))
    return paths
