"""Scenario files (TOML) into typed, validated dataclasses.

Strict: an unknown key, a wrong type or an out-of-range value raises `ScenarioError`
(a ValueError) naming the key and its table, before any simulation runs.

Top level
    kind        "rist" | "hvt" | "edt" | "push"                          (required)
    duration_s  float > 0                                                (required)
    seed        int >= 0 (default 0)    runs  int >= 1 (default 1)
    name, description   optional strings (reporting only)
[perturbation]  uniform +- ranges added to the nominal stance per run
    q_rad       scalar or 3-list, rad (default 0)
    qd_rad_s    scalar or 3-list, rad/s (default 0)
[reference]
    height      list of [t_s, h_m]: piecewise constant from each t_s on; the first t_s is 0,
                times strictly increasing, heights in [0.5, 1.05] m and inside the
                firmware's h_ref_min..h_ref_max (read from the core) (default [[0, 0.9]])
    torso_rad   torso elevation reference, rad, in (0, pi) (default pi/2)
[[push]]        zero or more; required for kind "edt" and "push"
    t_s, force_n (magnitude >= 0), duration_s (> 0),
    body        "shank" | "thigh" | "torso" (default "torso"; applied at the body's COM)
    direction   +1 / -1, or "+x" / "-x" (default +1)
[plant]
    mass_scale, length_scale   scalar or 3-list (shank, thigh, torso), default 1
    randomize   bool (default false).  When true, mass_scale and length_scale are ranges
                [lo, hi] (one pair for all links, or three pairs) and every run draws its
                own factors uniformly from them with the run's seed.
    actuation_delay_ms   whole ms, 0..50 (default 0)
    encoder     "ideal" | "mit" (default "ideal")
    velocity_noise_std   rad/s >= 0 (default 0)
    payload_kg  point mass at the top of the torso, kg, 0..50 (default 0)
    com_offset  link COM as a fraction of the link from its joint, per link, (0.05, 0.95)
                (default 0.5: the midpoint, as the model has it)
    torque_scale         motor torque-constant error per joint, 0.5..1.5 (default 1)
    joint_friction_nm    Coulomb friction per joint, N m, 0..20 (default 0)
    ground_slope_rad     ground (and foot) tilt about y, -0.3..0.3, + lifts the toe (default 0)
                With randomize = true each of these five is a range as well ([lo, hi];
                per link or joint: one pair or three), drawn per run.
                A plant with any key off its default is judged by the mismatch criteria.
[controller]    -> sim_bridge.transport.ControllerSettings
    solver "newton"|"ngd", horizon 1..20, mpc_period_ticks >= 1, precision "float"|"double"

Per-run draws (`Scenario.draw(i)`) use numpy's generator seeded with [seed, i], so run i of
a scenario is the same on every machine and in any worker order.
"""
from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from sim_bridge.plant import NOMINAL_Q, PlantConfig, PushSpec
from sim_bridge.transport import ControllerSettings

KINDS = ("rist", "hvt", "edt", "push")
BODIES = ("shank", "thigh", "torso")
H_RANGE = (0.5, 1.05)         # m: COM heights the TPM can hold with its torso upright
SCALE_RANGE = (0.5, 2.0)      # sane plant scale factors
HORIZON_MAX = 20              # firmware BC_P_MAX
Vec3 = tuple[float, float, float]


class ScenarioError(ValueError):
    """A scenario file is malformed; the message names the key and the table."""


@dataclass(frozen=True)
class Perturbation:
    q_rad: Vec3 = (0.0, 0.0, 0.0)
    qd_rad_s: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True)
class Reference:
    height: tuple[tuple[float, float], ...] = ((0.0, 0.9),)
    torso_rad: float = math.pi / 2

    def h_at(self, t: float) -> float:
        """Height reference at time t (piecewise constant, each entry from its t_s on)."""
        h = self.height[0][1]
        for ts, hv in self.height:
            if t + 1e-12 >= ts:
                h = hv
            else:
                break
        return h

    def step_times(self) -> list[float]:
        return [ts for ts, _ in self.height[1:]]


@dataclass(frozen=True)
class Push:
    t_s: float
    force_n: float
    duration_s: float
    body: str = "torso"
    direction: int = 1

    @property
    def impulse_ns(self) -> float:
        return self.direction * self.force_n * self.duration_s

    def spec(self) -> PushSpec:
        return PushSpec(t_s=self.t_s, force_n=self.direction * self.force_n,
                        duration_s=self.duration_s, body=self.body)


@dataclass(frozen=True)
class PlantSettings:
    mass_scale: Any = (1.0, 1.0, 1.0)       # Vec3, or ((lo, hi),) * 3 when randomize
    length_scale: Any = (1.0, 1.0, 1.0)
    randomize: bool = False
    actuation_delay_ms: float = 0.0
    encoder: str = "ideal"
    velocity_noise_std: float = 0.0
    # Vec3 / float, or ranges when randomize (see _PLANT_ERRORS)
    payload_kg: Any = 0.0
    com_offset: Any = (0.5, 0.5, 0.5)
    torque_scale: Any = (1.0, 1.0, 1.0)
    joint_friction_nm: Any = (0.0, 0.0, 0.0)
    ground_slope_rad: Any = 0.0

    def draw_errors(self, rng: np.random.Generator) -> dict[str, Any]:
        """The five plant errors of one run (ranges drawn uniformly when randomize)."""
        out: dict[str, Any] = {}
        for key, (per_link, _lo, _hi, _dflt) in _PLANT_ERRORS.items():
            v = getattr(self, key)
            if self.randomize:
                pairs = v if per_link else (v,)
                drawn = tuple(float(rng.uniform(lo, hi)) for lo, hi in pairs)
                out[key] = drawn if per_link else drawn[0]
            else:
                out[key] = v
        return out


# [plant] error keys: per link/joint?, bounds, default.
_PLANT_ERRORS: dict[str, tuple[bool, float, float, float]] = {
    "payload_kg": (False, 0.0, 50.0, 0.0),
    "com_offset": (True, 0.05, 0.95, 0.5),
    "torque_scale": (True, 0.5, 1.5, 1.0),
    "joint_friction_nm": (True, 0.0, 20.0, 0.0),
    "ground_slope_rad": (False, -0.3, 0.3, 0.0),
}


@dataclass(frozen=True)
class RunSpec:
    """One run of a scenario, everything drawn."""
    index: int
    seed: int
    q0: np.ndarray
    qd0: np.ndarray
    plant: PlantConfig
    pushes: tuple[PushSpec, ...]


@dataclass(frozen=True)
class Scenario:
    kind: str
    duration_s: float
    seed: int = 0
    runs: int = 1
    name: str = ""
    description: str = ""
    perturbation: Perturbation = field(default_factory=Perturbation)
    reference: Reference = field(default_factory=Reference)
    pushes: tuple[Push, ...] = ()
    plant: PlantSettings = field(default_factory=PlantSettings)
    controller: ControllerSettings = field(default_factory=ControllerSettings)
    source: str = ""

    def draw(self, index: int) -> RunSpec:
        """Run `index`: initial state and (if randomize) plant scales from [seed, index]."""
        rng = np.random.default_rng([self.seed, index])
        dq = rng.uniform(-1.0, 1.0, 3) * np.array(self.perturbation.q_rad)
        dqd = rng.uniform(-1.0, 1.0, 3) * np.array(self.perturbation.qd_rad_s)
        p = self.plant
        if p.randomize:
            ms = tuple(float(rng.uniform(lo, hi)) for lo, hi in p.mass_scale)
            ls = tuple(float(rng.uniform(lo, hi)) for lo, hi in p.length_scale)
        else:
            ms, ls = tuple(p.mass_scale), tuple(p.length_scale)
        noise_seed = int(rng.integers(0, 2**31 - 1))
        # A generator of their own, so adding these keys changed no earlier draw.
        errs = p.draw_errors(np.random.default_rng([self.seed, index, 1]))
        cfg = PlantConfig(mass_scale=ms, length_scale=ls,
                          actuation_delay_ms=p.actuation_delay_ms, encoder=p.encoder,
                          velocity_noise_std=p.velocity_noise_std, seed=noise_seed, **errs)
        return RunSpec(index=index, seed=self.seed, q0=NOMINAL_Q + dq, qd0=dqd, plant=cfg,
                       pushes=tuple(x.spec() for x in self.pushes))


# ---------------------------------------------------------------- parsing helpers
def _where(table: str, key: str) -> str:
    return f"'{key}'" if not table else f"'{key}' in [{table}]"


def _check_keys(d: dict, allowed: set[str], table: str) -> None:
    for k in d:
        if k not in allowed:
            where = f"table [{table}]" if table else "the top level"
            raise ScenarioError(f"unknown key '{k}' in {where}; allowed: "
                                f"{', '.join(sorted(allowed))}")


def _num(v: Any, table: str, key: str, lo: float | None = None, hi: float | None = None,
         lo_open: bool = False) -> float:
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise ScenarioError(f"{_where(table, key)} must be a number, got "
                            f"{type(v).__name__} {v!r}")
    x = float(v)
    if not math.isfinite(x):
        raise ScenarioError(f"{_where(table, key)} must be finite, got {v!r}")
    if lo is not None and (x < lo or (lo_open and x == lo)):
        raise ScenarioError(f"{_where(table, key)} = {v!r} must be {'>' if lo_open else '>='}"
                            f" {lo:g}")
    if hi is not None and x > hi:
        raise ScenarioError(f"{_where(table, key)} = {v!r} must be <= {hi:g}")
    return x


def _int(v: Any, table: str, key: str, lo: int | None = None, hi: int | None = None) -> int:
    if isinstance(v, bool) or not isinstance(v, int):
        raise ScenarioError(f"{_where(table, key)} must be an integer, got "
                            f"{type(v).__name__} {v!r}")
    if lo is not None and v < lo:
        raise ScenarioError(f"{_where(table, key)} = {v} must be >= {lo}")
    if hi is not None and v > hi:
        raise ScenarioError(f"{_where(table, key)} = {v} must be <= {hi}")
    return v


def _str(v: Any, table: str, key: str, choices: tuple[str, ...] | None = None) -> str:
    if not isinstance(v, str):
        raise ScenarioError(f"{_where(table, key)} must be a string, got "
                            f"{type(v).__name__} {v!r}")
    if choices is not None and v not in choices:
        raise ScenarioError(f"{_where(table, key)} = {v!r} must be one of "
                            f"{', '.join(repr(c) for c in choices)}")
    return v


def _bool(v: Any, table: str, key: str) -> bool:
    if not isinstance(v, bool):
        raise ScenarioError(f"{_where(table, key)} must be true or false, got {v!r}")
    return v


def _vec3(v: Any, table: str, key: str, lo: float | None = None, hi: float | None = None,
          lo_open: bool = False) -> Vec3:
    if isinstance(v, list):
        if len(v) != 3:
            raise ScenarioError(f"{_where(table, key)} must be a number or a list of 3 "
                                f"numbers (ankle/shank, knee/thigh, hip/torso), got {len(v)}")
        return tuple(_num(x, table, key, lo, hi, lo_open) for x in v)  # type: ignore
    x = _num(v, table, key, lo, hi, lo_open)
    return (x, x, x)


def _ranges3(v: Any, table: str, key: str, bounds: tuple[float, float] = SCALE_RANGE
             ) -> tuple[tuple[float, float], ...]:
    """[lo, hi] for all links, or three [lo, hi] pairs."""
    def pair(p: Any) -> tuple[float, float]:
        if not (isinstance(p, list) and len(p) == 2):
            raise ScenarioError(f"{_where(table, key)} with randomize = true must be "
                                f"[lo, hi] or three [lo, hi] pairs, got {p!r}")
        lo, hi = (_num(x, table, key, *bounds) for x in p)
        if lo > hi:
            raise ScenarioError(f"{_where(table, key)}: range [{lo:g}, {hi:g}] has lo > hi")
        return lo, hi
    if isinstance(v, list) and len(v) == 3 and all(isinstance(p, list) for p in v):
        return tuple(pair(p) for p in v)
    return (pair(v),) * 3


def _plant_error(t: dict, key: str, randomize: bool) -> Any:
    """One of the [plant] error keys: a value (or, with randomize, a range) in bounds."""
    per_link, lo, hi, dflt = _PLANT_ERRORS[key]
    v = t.get(key)
    if v is None:
        return ((dflt, dflt),) * 3 if randomize and per_link else (
            (dflt, dflt) if randomize else ((dflt,) * 3 if per_link else dflt))
    if per_link:
        return _ranges3(v, "plant", key, (lo, hi)) if randomize else _vec3(v, "plant", key, lo, hi)
    if randomize:
        return _ranges3(v, "plant", key, (lo, hi))[0]
    return _num(v, "plant", key, lo, hi)


def _table(d: dict, key: str) -> dict:
    v = d.get(key, {})
    if not isinstance(v, dict):
        raise ScenarioError(f"'{key}' must be a table [{key}], got {type(v).__name__}")
    return v


# ---------------------------------------------------------------- parsing
def parse(data: dict, source: str = "") -> Scenario:
    """Validate a parsed TOML document into a Scenario (raises ScenarioError)."""
    _check_keys(data, {"kind", "duration_s", "seed", "runs", "name", "description",
                       "perturbation", "reference", "push", "plant", "controller"}, "")
    for req in ("kind", "duration_s"):
        if req not in data:
            raise ScenarioError(f"missing required key '{req}' at the top level")
    kind = _str(data["kind"], "", "kind", KINDS)
    duration = _num(data["duration_s"], "", "duration_s", 0.0, 3600.0, lo_open=True)
    seed = _int(data.get("seed", 0), "", "seed", 0, 2**63 - 1)
    runs = _int(data.get("runs", 1), "", "runs", 1, 1_000_000)
    name = _str(data.get("name", ""), "", "name")
    description = _str(data.get("description", ""), "", "description")

    t = _table(data, "perturbation")
    _check_keys(t, {"q_rad", "qd_rad_s"}, "perturbation")
    pert = Perturbation(q_rad=_vec3(t.get("q_rad", 0.0), "perturbation", "q_rad", 0.0, 1.0),
                        qd_rad_s=_vec3(t.get("qd_rad_s", 0.0), "perturbation", "qd_rad_s",
                                       0.0, 10.0))

    t = _table(data, "reference")
    _check_keys(t, {"height", "torso_rad"}, "reference")
    prof = t.get("height", [[0.0, 0.9]])
    if not isinstance(prof, list) or not prof:
        raise ScenarioError("'height' in [reference] must be a non-empty list of [t_s, h_m]")
    height: list[tuple[float, float]] = []
    for i, e in enumerate(prof):
        if not (isinstance(e, list) and len(e) == 2):
            raise ScenarioError(f"'height' in [reference]: entry {i} must be [t_s, h_m], "
                                f"got {e!r}")
        ts = _num(e[0], "reference", f"height[{i}] t_s", 0.0)
        h = _num(e[1], "reference", f"height[{i}] h_m", *H_RANGE)
        if i == 0 and ts != 0.0:
            raise ScenarioError(f"'height' in [reference] must start at t_s = 0, got {ts:g}")
        if height and ts <= height[-1][0]:
            raise ScenarioError(f"'height' in [reference] must be strictly increasing in "
                                f"time: entry {i} t_s = {ts:g} after {height[-1][0]:g}")
        if ts >= duration:
            raise ScenarioError(f"'height' in [reference]: entry {i} t_s = {ts:g} is not "
                                f"before duration_s = {duration:g}")
        height.append((ts, h))
    ref = Reference(height=tuple(height),
                    torso_rad=_num(t.get("torso_rad", math.pi / 2), "reference", "torso_rad",
                                   0.0, math.pi, lo_open=True))

    plist = data.get("push", [])
    if isinstance(plist, dict):
        plist = [plist]
    if not isinstance(plist, list):
        raise ScenarioError("'push' must be an array of tables [[push]]")
    pushes = []
    for i, p in enumerate(plist):
        tab = f"push #{i + 1}"
        if not isinstance(p, dict):
            raise ScenarioError(f"[[push]] entry {i + 1} must be a table")
        _check_keys(p, {"t_s", "force_n", "duration_s", "body", "direction"}, tab)
        for req in ("t_s", "force_n", "duration_s"):
            if req not in p:
                raise ScenarioError(f"missing key '{req}' in [{tab}]")
        ts = _num(p["t_s"], tab, "t_s", 0.0)
        dur = _num(p["duration_s"], tab, "duration_s", 0.0, 10.0, lo_open=True)
        if ts + dur > duration:
            raise ScenarioError(f"[{tab}] ends at {ts + dur:g} s, after duration_s = "
                                f"{duration:g}")
        direction = p.get("direction", 1)
        if isinstance(direction, str):
            if direction not in ("+x", "-x"):
                raise ScenarioError(f"'direction' in [{tab}] = {direction!r} must be +1, -1, "
                                    f"'+x' or '-x'")
            direction = 1 if direction == "+x" else -1
        else:
            d = _num(direction, tab, "direction")
            if d not in (1.0, -1.0):
                raise ScenarioError(f"'direction' in [{tab}] = {direction!r} must be +1 or -1")
            direction = int(d)
        pushes.append(Push(t_s=ts, force_n=_num(p["force_n"], tab, "force_n", 0.0, 1e5),
                           duration_s=dur, body=_str(p.get("body", "torso"), tab, "body",
                                                     BODIES), direction=direction))
    if kind in ("edt", "push") and not pushes:
        raise ScenarioError(f"kind = '{kind}' needs at least one [[push]]")

    t = _table(data, "plant")
    _check_keys(t, {"mass_scale", "length_scale", "randomize", "actuation_delay_ms",
                    "encoder", "velocity_noise_std", *_PLANT_ERRORS}, "plant")
    randomize = _bool(t.get("randomize", False), "plant", "randomize")
    if randomize:
        ms: Any = _ranges3(t.get("mass_scale", [1.0, 1.0]), "plant", "mass_scale")
        ls: Any = _ranges3(t.get("length_scale", [1.0, 1.0]), "plant", "length_scale")
    else:
        ms = _vec3(t.get("mass_scale", 1.0), "plant", "mass_scale", *SCALE_RANGE)
        ls = _vec3(t.get("length_scale", 1.0), "plant", "length_scale", *SCALE_RANGE)
    delay = _num(t.get("actuation_delay_ms", 0.0), "plant", "actuation_delay_ms", 0.0, 50.0)
    if delay != round(delay):
        raise ScenarioError(f"'actuation_delay_ms' in [plant] = {delay:g} must be a whole "
                            f"number of 1 ms steps")
    plant = PlantSettings(mass_scale=ms, length_scale=ls, randomize=randomize,
                          actuation_delay_ms=delay,
                          encoder=_str(t.get("encoder", "ideal"), "plant", "encoder",
                                       ("ideal", "mit")),
                          velocity_noise_std=_num(t.get("velocity_noise_std", 0.0), "plant",
                                                  "velocity_noise_std", 0.0, 10.0),
                          **{key: _plant_error(t, key, randomize) for key in _PLANT_ERRORS})

    t = _table(data, "controller")
    _check_keys(t, {"solver", "horizon", "mpc_period_ticks", "precision"}, "controller")
    dflt = ControllerSettings()
    ctrl = ControllerSettings(
        solver=_str(t.get("solver", dflt.solver), "controller", "solver", ("newton", "ngd")),
        horizon=_int(t.get("horizon", dflt.horizon), "controller", "horizon", 1, HORIZON_MAX),
        mpc_period_ticks=_int(t.get("mpc_period_ticks", dflt.mpc_period_ticks), "controller",
                              "mpc_period_ticks", 1, 1000),
        precision=_str(t.get("precision", dflt.precision), "controller", "precision",
                       ("float", "double")))

    _check_firmware_heights(ref, ctrl.precision)
    return Scenario(kind=kind, duration_s=duration, seed=seed, runs=runs, name=name,
                    description=description, perturbation=pert, reference=ref,
                    pushes=tuple(pushes), plant=plant, controller=ctrl, source=source)


def _check_firmware_heights(ref: Reference, precision: str) -> None:
    """Refuse heights the firmware rejects: outside its h_ref_min..h_ref_max a sample is
    invalid input, rejected and held, and a run of them latches a fault. The limits are the
    core's own (through the binding, so they cannot drift from bc_ctrl_cfg_default)."""
    from sim_bridge.core import h_ref_limits
    lo, hi = h_ref_limits(precision)
    for i, (_, h) in enumerate(ref.height):
        if h < lo or h > hi:
            name, lim = ("h_ref_min", lo) if h < lo else ("h_ref_max", hi)
            raise ScenarioError(f"'height[{i}] h_m' in [reference] = {h:g} is outside the "
                                f"firmware's range: its {name} is {lim:.6g} m "
                                f"(bc_ctrl_cfg_default, {precision} core)")


def loads(text: str, source: str = "<string>") -> Scenario:
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as e:
        raise ScenarioError(f"{source}: not valid TOML: {e}") from None
    try:
        return parse(data, source)
    except ScenarioError as e:
        raise ScenarioError(f"{source}: {e}") from None


def read_text(path: str | Path) -> str:
    """A scenario file's text. TOML is UTF-8: other bytes are a ScenarioError, like any
    malformed file (FileNotFoundError when it does not exist)."""
    path = Path(path)
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as e:
        raise ScenarioError(f"{path.name}: not UTF-8 text (TOML is UTF-8): byte "
                            f"0x{e.object[e.start]:02x} at offset {e.start}") from None


def load(path: str | Path) -> Scenario:
    path = Path(path)
    return loads(read_text(path), source=path.name)
