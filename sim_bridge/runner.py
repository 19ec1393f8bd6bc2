"""One closed-loop run of a scenario: scenario -> Plant -> transport -> Recorder -> metrics.

Tick k (1 kHz control, MuJoCo timestep 1 ms): the plant's measurement at t_k (through its
encoder model) goes to the controller as seq = k, t = t_k; the controller's torque drives
the plant over [t_k, t_k + 1 ms]; the Recorder keeps the row (run.npz, see sim_bridge.plant)
and sim_bridge.metrics turns the rows into the run JSON.

    scn = scenario.load("tests/scenarios/rist.toml")
    tr = make_transport("inproc", scn.controller)
    try:
        result = run_scenario(scn, 0, tr, Path("out"))
    finally:
        tr.close()

Transports are anything with the `sim_bridge.transport.Transport` interface; "inproc" is
the C core through ctypes, "lcm" and "can" come from `sim_bridge.hil.transports`
(imported lazily).
"""
from __future__ import annotations

import dataclasses
import importlib
import importlib.util
import math
import time
import tomllib
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from . import metrics
from .plant import (Plant, PlantConfig, PushSpec, Recorder, mismatched_keys, plant_json,
                    plant_link_model)
from .scenario import Scenario, ScenarioError, parse, read_text
from .transport import ControllerSettings, StepInput, Transport

TRANSPORTS = ("inproc", "lcm", "can", "pil")
HIL_TRANSPORTS = ("lcm", "can")


class TransportUnavailable(RuntimeError):
    """A transport was asked for that this installation cannot provide."""


# ---------------------------------------------------------------- scenario loading
def load_scenario(path: str | Path, duration_s: float | None = None) -> Scenario:
    """Load and validate a scenario file; `duration_s` overrides the file's duration.

    The override goes through the same validation (a height step or push after the new end
    is refused by name). Raises ScenarioError for a malformed file, FileNotFoundError when
    it does not exist.
    """
    path = Path(path)
    text = read_text(path)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{path.name}: not valid TOML: {e}") from None
    if duration_s is not None:
        data["duration_s"] = duration_s
    try:
        return parse(data, path.name)
    except ScenarioError as e:
        extra = f" (with --duration {duration_s:g})" if duration_s is not None else ""
        raise ScenarioError(f"{path.name}{extra}: {e}") from None


# ---------------------------------------------------------------- transports
def make_transport(name: str, settings: ControllerSettings | None = None) -> Transport:
    """A controller transport by name: "inproc" (C core, ctypes), "lcm" or "can" (HIL).

    The HIL transports live in the sim_bridge.hil package (sim_bridge.hil.transports), which
    never imports this module's callers' side back: runner -> hil.transports, one way.
    """
    settings = settings or ControllerSettings()
    if name == "inproc":
        from .inproc import InprocTransport
        return InprocTransport(settings)
    if name == "pil":                   # the image on the emulated Cortex-M4F (docs/pil.md)
        from .pil import PilTransport, PilUnavailable
        try:
            return PilTransport(settings)
        except PilUnavailable as e:
            raise TransportUnavailable(str(e)) from None
    if name in HIL_TRANSPORTS:
        if importlib.util.find_spec("sim_bridge.hil") is None:
            raise TransportUnavailable(
                f"transport {name!r} needs the HIL package sim_bridge.hil, which is not "
                f"installed in this tree; use --transport inproc")
        from .hil.transports import make_transport as make_hil_transport
        return make_hil_transport(name, settings)
    raise TransportUnavailable(f"unknown transport {name!r}; choose one of "
                               f"{', '.join(TRANSPORTS)}")


# ---------------------------------------------------------------- one run
def gravity_torque(plant: Plant) -> np.ndarray:
    """qfrc_bias (gravity + Coriolis) at the plant's current, forwarded state (N m)."""
    mujoco.mj_forward(plant.model, plant.data)
    return plant.data.qfrc_bias.copy()


def _failed_hard(meas: Any, report: Any, out: Any, tau_max: np.ndarray) -> bool:
    """A tick that already makes the run fail (metrics' clean-run conditions)."""
    return bool(out.faults or meas.branch_flip or meas.limit_hit.any() or report.tipped
                or report.slipped or np.any(np.abs(out.tau) > tau_max + 1e-9))


def oracle_refusal(cfg: PlantConfig) -> str | None:
    """Why the controller's model cannot be told this plant (None: it can)."""
    bad = [k for k in ("payload_kg", "com_offset") if k in mismatched_keys(cfg)]
    return (f"oracle_model: the controller's model cannot hold {', '.join(bad)} (each "
            f"link's COM at its midpoint, no payload)") if bad else None


def tell_plant_model(transport: Transport, cfg: PlantConfig) -> dict[str, list[float]]:
    """Give the controller the plant's link masses (kg) and lengths (m); return them.

    Only errors that the controller's model can hold: a payload or moved link COMs (the
    model puts each COM at its link's midpoint) are refused, and so is a transport that
    cannot re-configure the core between runs (HIL, PIL: the firmware's model is built in).
    """
    why = oracle_refusal(cfg)
    if why:
        raise ScenarioError(why)
    tell = getattr(transport, "tell_model", None)
    if tell is None:
        raise TransportUnavailable(f"oracle_model needs a transport that can re-configure the "
                                   f"core (inproc), not {type(transport).__name__}")
    mass, length = plant_link_model(cfg)
    tell(mass, length)
    return {"mass_kg": [float(x) for x in mass], "length_m": [float(x) for x in length]}


def run_scenario(scn: Scenario, run_index: int, transport: Transport, out_dir: Path | None,
                 *, plots: bool = True, video: bool = False, seed: int | None = None,
                 stop_on_fail: bool = False, video_kw: dict[str, Any] | None = None,
                 oracle_model: bool = False) -> dict[str, Any]:
    """Run `scn.draw(run_index)` closed loop through `transport`; return the run JSON.

    seed: overrides the scenario's base seed (the draw is from [seed, run_index]).
    out_dir: if given, writes run.npz, run.json, the plots (plots=True) and run.mp4
    (video=True; video_kw go to sim_bridge.video.render_video: fps, width,
    height, max_s) there. stop_on_fail: end the run at the first tick that already fails it
    (fault, joint limit, foot violation, branch flip, torque over limit); the JSON then
    covers the ticks run and says `stopped_early`. Used by the push sweep.
    oracle_model: tell the controller the drawn plant's link masses and lengths before the
    run (inproc only; a diagnostic: how much of a mismatch campaign's failures is
    estimation, and how much is beyond the recovery itself). The run JSON then carries
    `oracle_model`, and its pass criteria are unchanged.
    """
    if seed is not None:
        scn = dataclasses.replace(scn, seed=int(seed))
    spec = scn.draw(run_index)
    wall0 = time.perf_counter()
    plant = Plant(spec.plant)
    pushes: tuple[PushSpec, ...] = spec.pushes
    meas = plant.reset(spec.q0, spec.qd0, pushes=pushes)
    # Pre-fill a delay FIFO with the start state's gravity torque, so the robot does not
    # sag during the first delay_steps ticks (and reset again with that fill).
    if plant.delay_steps:
        # The commands that held it before the release; the ankle's within the foot,
        # since no hold could push the centre of pressure past the toe or heel.
        fill = gravity_torque(plant) / plant.gear
        edge = 0.98 * plant.cfg.d_max * plant.mass * plant.g / plant.gear[0]
        fill[0] = float(np.clip(fill[0], -edge, edge))
        meas = plant.reset(spec.q0, spec.qd0, tau_fill=fill, pushes=pushes)
    transport.reset(scn.controller)
    told = tell_plant_model(transport, spec.plant) if oracle_model else None
    # The real capture point at the release (m, x + xd / omega, omega = sqrt(g / z)):
    # where a run starts against the foot, whatever the controller's model says.
    cp0 = float(meas.com[0] + meas.com_vel[0] / math.sqrt(plant.g / meas.com[1]))
    rec = Recorder()
    ref = scn.reference
    n_ticks = int(round(scn.duration_s / plant.dt))
    tau_max = plant.tau_max
    stopped_early = False
    for k in range(n_ticks):
        t = k * plant.dt
        h_ref = ref.h_at(t)
        out = transport.step(StepInput(t_s=t, seq=k, q=meas.q, qd=meas.qd, h_ref=h_ref,
                                       torso_ref=ref.torso_rad, enable=True))
        report, nxt = plant.step(out.tau)
        rec.append(meas, out, report, h_ref, ref.torso_rad)
        if stop_on_fail and _failed_hard(meas, report, out, tau_max):
            stopped_early = True
            break
        meas = nxt
        if not (np.all(np.isfinite(meas.q_true)) and np.all(np.abs(meas.q_true) < 1e3)):
            stopped_early = True        # the simulation blew up: keep what is finite
            break
    arrays = rec.arrays(plant)          # its "seed" is the plant's noise seed
    arrays["scenario_seed"] = np.array(int(scn.seed))
    arrays["run_index"] = np.array(int(run_index))
    result = metrics.summarize(arrays, scn.kind, mismatch=mismatched_keys(spec.plant))
    wall = time.perf_counter() - wall0
    result.update(scenario=scn.name or scn.kind, run_index=int(run_index), seed=int(scn.seed),
                  duration_s=float(scn.duration_s), ticks=len(rec.rows),
                  stopped_early=stopped_early, wall_s=round(wall, 3),
                  realtime_factor=round(len(rec.rows) * plant.dt / wall, 2) if wall else None,
                  plant=plant_json(spec.plant), initial_capture_point_m=cp0,
                  q0=[float(x) for x in spec.q0], qd0=[float(x) for x in spec.qd0])
    if told is not None:
        result["oracle_model"] = told
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        npz = out_dir / "run.npz"
        np.savez_compressed(npz, **arrays)
        files = {"npz": npz.name}
        if plots:
            from .plots import plot_run
            files["plots"] = [p.name for p in plot_run(npz, out_dir)]
        if video:
            from .video import render_video
            try:
                files["video"] = render_video(npz, out_dir / "run.mp4",
                                              **(video_kw or {})).name
            except Exception as e:  # noqa: BLE001 - a missing GL stack must not lose the run
                files["video"] = None
                result["video_error"] = str(e)[-500:]
        files["json"] = "run.json"
        result["files"] = files
        (out_dir / "run.json").write_text(json_dumps(result, indent=2) + "\n")
    return result


def json_dumps(obj: Any, **kw: Any) -> str:
    """json.dumps that turns numpy scalars and non-finite floats into JSON values."""
    import json

    def default(o: Any) -> Any:
        if isinstance(o, np.generic):
            return o.item()
        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, Path):
            return str(o)
        raise TypeError(f"not JSON serialisable: {type(o).__name__}")

    def clean(o: Any) -> Any:
        if isinstance(o, float) and not math.isfinite(o):
            return None
        if isinstance(o, dict):
            return {str(k): clean(v) for k, v in o.items()}
        if isinstance(o, (list, tuple)):
            return [clean(v) for v in o]
        return o

    return json.dumps(clean(obj), default=default, allow_nan=False, **kw)
