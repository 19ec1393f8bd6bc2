"""The MuJoCo plant of the bench: the TPM of models/tpm.xml with its sensors and foot checks.

`Plant` wraps one mujoco model/data pair (no global state):

- load: `Plant(PlantConfig(...))`; `mass_scale` / `length_scale` (one factor per link:
  shank, thigh, torso) edit the MJCF before it is compiled, so masses, link lengths, COM
  positions, sites and child-body positions scale together (rotational inertia stays 1e-6).
  The "nominal" keyframe is the nominal plant's stance; `stance_q(model)` solves a scaled
  plant's own (x_c = 0, z_c = h, torso angle given).
- `reset(q, qd)` sets the state (time 0) and returns the first `Measurement`.
- `step(tau)` applies a torque command for one timestep (1 ms) and returns a `StepReport`
  (the ground force over that step, foot checks) plus the next `Measurement`.
  * actuation delay: a FIFO of `delay_steps = actuation_delay_ms / dt` torque commands;
    the FIFO starts filled with `tau_fill` (reset argument, default zeros).
  * commands are clamped to the actuator range (+-250 N m) as MuJoCo does; `tau` in the log
    is the controller's command, `tau_applied` what reached the joints.
  * pushes: a horizontal force at a body's COM through `xfrc_applied` for every step whose
    start time lies in [t_s, t_s + duration_s); the impulse is exactly F * n_steps * dt.
- encoder model: "ideal" (q, qd as simulated) or "mit" (MIT mini-cheetah CAN ranges of
  SPEC section 7: position +-12.5 rad in 16 bits, velocity +-65 rad/s in 12 bits,
  x_int = round((x - min)(2^bits - 1)/(max - min)) clamped, decoded back); velocity noise
  N(0, velocity_noise_std) is added before quantisation.  The controller sees only these.

Ground force, independent of any controller model: the COM velocity v is measured before
and after each step, c_ddot = (v1 - v0) / dt, and f = m (c_ddot + g z_hat) - F_push (the
push acts on the robot directly, not through the foot).  Foot checks on every step, with
tolerances (`PlantConfig.foot_tol_n`, `foot_tol_nm`) because c_ddot is the step-average of
the acceleration while a controller constrains its value at the tick start:
    lifted:  f_z < -tol_n                         (counted as tipped)
    tipped:  lifted or |tau_ankle| > d_max f_z + tol_nm
    slipped: |f_x| > mu f_z + tol_n
tau_ankle is the applied ankle motor torque; a joint-limit stop torque is not added, since
touching a limit already fails a run.

run.npz (written by `Recorder`): row k is tick k at time t[k].  The state columns are the
plant state at t[k] (what the controller was given, through the encoder, is q_meas/qd_meas);
the controller columns are its output for that tick; the force columns cover the step
[t[k], t[k] + dt] driven by tau_applied[k].  N = number of ticks.

    t            (N,)   s       tick time
    q, qd        (N,3)  rad, rad/s   true joint state (STYLEGUIDE relative CCW angles)
    q_meas       (N,3)  rad     encoder output given to the controller
    qd_meas      (N,3)  rad/s
    tau          (N,3)  N m     controller command (StepOutput.tau)
    tau_applied  (N,3)  N m     torque applied over the step (after delay FIFO and clamp)
    com          (N,2)  m       true COM [x_c, z_c] relative to the ankle
    com_vel      (N,2)  m/s     true COM velocity
    torso        (N,)   rad     true torso elevation theta3 = q1 + q2 + q3
    lc_plant     (N,)   kg m^2/s  true centroidal angular momentum about +y (ALIP sign)
    L_plant      (N,)   kg m^2/s  true angular momentum about the ankle, +y
    f_ground     (N,2)  N       ground force on the robot [f_x, f_z] over the step
    tipped, slipped, lifted (N,) bool  foot checks of the step (see above)
    limit_hit    (N,3)  bool    joint within 1e-3 rad of (or past) a limit at t[k]
    branch_flip  (N,)   bool    knee q2 <= 0 (mirror posture) at t[k]
    push_force   (N,)   N       horizontal push force applied over the step (signed, +x)
    h_ref        (N,)   m       COM height reference given to the controller
    torso_ref    (N,)   rad     torso reference given to the controller
    mode, faults, mpc_code, mpc_iters (N,) int   StepOutput fields
    mpc_grad_norm (N,)  float   last MPC gradient norm
    solve_us     (N,)   us      controller step wall time (host)
    mpc_solved   (N,)   bool    an MPC solve ran in this tick
    alip         (N,2)  controller's measured [x_c, L]
    plan         (N,2)  controller's planned [L_c, u_a]
    com_ctrl     (N,2)  controller's measured [x_c, z_c]   (StepOutput.com)
    lc           (N,)   controller's measured L_c          (StepOutput.lc)
    est          (N,4)  offset-free estimator: w (N m), torso offset (rad), height-task
                        integral (m/s^2), load scale        (StepOutput.est)
    foot_scale   (N,)   fraction of the controller's foot and friction in use
    com_model    (N,2)  m  the nominal model's COM from the true joint angles (foot frame)
  scalars / metadata (0-d or small arrays):
    dt, mass (plant total), g, mu, d_max, tau_max, q_lo (3,), q_hi (3,),
    mass_scale (3,), length_scale (3,), actuation_delay_ms, encoder (str), seed,
    payload_kg, com_offset, torque_scale, joint_friction_nm, ground_slope_rad, mismatch
      (the three in the middle (3,); mismatch: some [plant] key differs from the nominal)

On a tilted ground (ground_slope_rad) com, com_vel, torso, lc_plant and L_plant are in the
world frame (gravity), with the ankle as origin; q stays relative, as the encoders see it;
f_ground is [along the ground, normal to it], the frame the foot checks need. tau_applied is
the joint torque, torque_scale x the clamped command; the ankle's foot check adds the
ankle joint's friction torque to it (it acts between foot and shank).
"""
from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from collections import deque
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Sequence

import mujoco
import numpy as np

REPO = Path(__file__).resolve().parent.parent
MODEL_PATH = REPO / "models" / "tpm.xml"

LINKS = ("shank", "thigh", "torso")
JOINTS = ("ankle", "knee", "hip")
NOMINAL_Q = np.array([0.938072446795394, 1.3836546090503896, -0.7509307290508871])

# MIT mini-cheetah CAN ranges (SPEC section 7)
MIT_P_RANGE = (-12.5, 12.5)
MIT_P_BITS = 16
MIT_V_RANGE = (-65.0, 65.0)
MIT_V_BITS = 12

LIMIT_MARGIN_RAD = 1e-3


def _vec3(x: float | Sequence[float], name: str) -> np.ndarray:
    a = np.broadcast_to(np.asarray(x, dtype=float), (3,)).copy()
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {x!r}")
    return a


@dataclass
class PlantConfig:
    """Plant options ([plant] table of a scenario, already drawn for one run)."""
    mass_scale: Sequence[float] = (1.0, 1.0, 1.0)      # per link: shank, thigh, torso
    length_scale: Sequence[float] = (1.0, 1.0, 1.0)
    actuation_delay_ms: float = 0.0                    # whole multiples of the timestep
    encoder: str = "ideal"                             # "ideal" or "mit"
    velocity_noise_std: float = 0.0                    # rad/s, added before quantisation
    seed: int = 0                                      # noise generator seed
    payload_kg: float = 0.0                            # point mass at the top of the torso
    com_offset: Sequence[float] = (0.5, 0.5, 0.5)      # link COM as a fraction of its length
    torque_scale: Sequence[float] = (1.0, 1.0, 1.0)    # motor torque-constant error per joint
    joint_friction_nm: Sequence[float] = (0.0, 0.0, 0.0)  # Coulomb friction per joint (N m)
    ground_slope_rad: float = 0.0                      # ground (and foot) tilt about y, + = toe up
    mu: float = 0.8                                    # foot friction coefficient
    d_max: float = 0.1                                 # foot half length (m)
    foot_tol_n: float = 0.5                            # force tolerance (N), ~0.13 % of m g
    foot_tol_nm: float = 0.05                          # ankle torque tolerance (N m)
    model_path: str | None = None                      # default: models/tpm.xml


@dataclass
class PushSpec:
    """A horizontal force at a body's COM: force_n signed along +x."""
    t_s: float
    force_n: float
    duration_s: float
    body: str = "torso"


@dataclass
class Measurement:
    t: float
    q: np.ndarray            # (3,) sensed (encoder model) joint angles, rad
    qd: np.ndarray           # (3,) sensed joint velocities, rad/s
    q_true: np.ndarray       # (3,)
    qd_true: np.ndarray      # (3,)
    com: np.ndarray          # (2,) [x_c, z_c], m
    com_vel: np.ndarray      # (2,) m/s
    torso: float             # rad, theta3
    lc: float                # centroidal angular momentum about +y, kg m^2/s
    L: float                 # angular momentum about the ankle, +y
    limit_hit: np.ndarray    # (3,) bool
    branch_flip: bool
    com_model: np.ndarray    # (2,) nominal model's COM from the true joint angles, foot frame


@dataclass
class StepReport:
    tau_applied: np.ndarray  # (3,) N m over the step
    push_force: float        # N along +x over the step
    f_ground: np.ndarray     # (2,) [f_x, f_z] N
    tipped: bool
    slipped: bool
    lifted: bool


def scale_mjcf(xml_text: str, mass_scale: Sequence[float],
               length_scale: Sequence[float]) -> str:
    """Return the TPM MJCF with link masses and lengths scaled (one factor per link)."""
    return edit_mjcf(xml_text, PlantConfig(mass_scale=mass_scale, length_scale=length_scale))


def edit_mjcf(xml_text: str, cfg: PlantConfig) -> str:
    """The TPM MJCF with the plant errors of cfg (the controller is told none of them):
    link masses and lengths scaled, link COMs at com_offset of each (scaled) link, a point
    payload at the top of the torso, motor gears = torque_scale, joint frictionloss, and
    the robot's base (the ankle, and with it the foot) tilted by ground_slope_rad."""
    ms = _vec3(cfg.mass_scale, "mass_scale")
    ls = _vec3(cfg.length_scale, "length_scale")
    co = _vec3(cfg.com_offset, "com_offset")
    ts = _vec3(cfg.torque_scale, "torque_scale")
    fr = _vec3(cfg.joint_friction_nm, "joint_friction_nm")
    if np.any(ms <= 0) or np.any(ls <= 0):
        raise ValueError("mass_scale and length_scale must be positive")
    if np.any(co <= 0) or np.any(co >= 1):
        raise ValueError(f"com_offset must lie in (0, 1), got {tuple(co)}")
    if np.any(ts <= 0) or np.any(fr < 0):
        raise ValueError("torque_scale must be positive and joint_friction_nm >= 0")
    if not (math.isfinite(cfg.payload_kg) and cfg.payload_kg >= 0):
        raise ValueError(f"payload_kg must be >= 0, got {cfg.payload_kg!r}")
    if not (math.isfinite(cfg.ground_slope_rad) and abs(cfg.ground_slope_rad) < 0.5):
        raise ValueError(f"ground_slope_rad must be in (-0.5, 0.5), got {cfg.ground_slope_rad!r}")
    root = ET.fromstring(xml_text)
    bodies = {b.get("name"): b for b in root.iter("body")}

    def scaled(text: str, s: float) -> str:
        return " ".join(repr(float(v) * s) for v in text.split())

    for i, name in enumerate(LINKS):
        body = bodies[name]
        inertial = body.find("inertial")
        assert inertial is not None, f"body {name} needs an <inertial>"
        inertial.set("mass", repr(float(inertial.get("mass")) * ms[i]))
        # The model's COM is at the midpoint: com_offset 0.5 keeps it there.
        inertial.set("pos", scaled(inertial.get("pos"), ls[i] * co[i] / 0.5))
        for g in body.findall("geom"):
            if g.get("fromto"):
                g.set("fromto", scaled(g.get("fromto"), ls[i]))
            elif g.get("pos"):
                g.set("pos", scaled(g.get("pos"), ls[i]))
        for s in body.findall("site"):
            s.set("pos", scaled(s.get("pos"), ls[i]))
        for child in body.findall("body"):      # next link starts at this link's tip
            child.set("pos", scaled(child.get("pos"), ls[i]))
        joint = body.find("joint")
        if joint is not None and fr[i] > 0:
            joint.set("frictionloss", repr(float(fr[i])))
    if cfg.payload_kg > 0:
        torso = bodies["torso"]
        tip = torso.find("geom").get("fromto").split()[3:]
        pay = ET.SubElement(torso, "body", name="payload", pos=" ".join(tip))
        ET.SubElement(pay, "inertial", pos="0 0 0", mass=repr(float(cfg.payload_kg)),
                      diaginertia="1e-6 1e-6 1e-6")
    motors = {mt.get("joint"): mt for mt in root.find("actuator").findall("motor")}
    for i, name in enumerate(JOINTS):
        if ts[i] != 1:
            motors[name].set("gear", repr(float(ts[i])))
    if cfg.ground_slope_rad:
        # A rotation about -y by the slope (the hinges' CCW sense) lifts the foot's +x end.
        eul = f"0 {-float(cfg.ground_slope_rad)!r} 0"
        bodies["shank"].set("euler", eul)
        for g in root.find("worldbody").findall("geom"):
            if g.get("name") == "foot":
                g.set("euler", eul)
    return ET.tostring(root, encoding="unicode")


def load_model(mass_scale: Sequence[float] = (1, 1, 1), length_scale: Sequence[float] = (1, 1, 1),
               model_path: str | Path | None = None,
               config: PlantConfig | None = None) -> mujoco.MjModel:
    """The compiled plant: config's errors if given, else only the two scales."""
    text = Path(model_path or MODEL_PATH).read_text()
    cfg = config or PlantConfig(mass_scale=mass_scale, length_scale=length_scale)
    if not is_nominal_model(cfg):
        text = edit_mjcf(text, cfg)
    return mujoco.MjModel.from_xml_string(text)


_MODEL_KEYS = ("mass_scale", "length_scale", "payload_kg", "com_offset", "torque_scale",
               "joint_friction_nm", "ground_slope_rad")
# [plant] keys that make the robot differ from the controller's model (the encoder, its
# noise and the delay are measurement and actuation, not the model).
MISMATCH_KEYS = _MODEL_KEYS + ("actuation_delay_ms", "encoder", "velocity_noise_std")


def _differs(cfg: PlantConfig, key: str) -> bool:
    ref = getattr(PlantConfig(), key)
    val = getattr(cfg, key)
    if isinstance(ref, str):
        return val != ref
    return bool(np.any(np.asarray(val, dtype=float) != np.asarray(ref, dtype=float)))


def is_nominal_model(cfg: PlantConfig) -> bool:
    return not any(_differs(cfg, k) for k in _MODEL_KEYS)


def mismatched_keys(cfg: PlantConfig) -> list[str]:
    """The [plant] keys of cfg that differ from the nominal plant."""
    return [k for k in MISMATCH_KEYS if _differs(cfg, k)]


def plant_json(cfg: PlantConfig) -> dict[str, Any]:
    """The run JSON's `plant` object: every [plant] key as drawn for this run."""
    out: dict[str, Any] = {}
    for k in MISMATCH_KEYS:
        v = getattr(cfg, k)
        out[k] = v if isinstance(v, str) else (
            float(v) if np.ndim(v) == 0 else [float(x) for x in v])
    return out


# Nominal model (SPEC section 2): what the controller believes, for the height criterion.
_NOM_LEN = np.array([0.5, 0.5, 0.6])
_NOM_MASS = np.array([5.0, 5.0, 30.0])


def plant_link_model(cfg: PlantConfig) -> tuple[np.ndarray, np.ndarray]:
    """The plant's link masses (kg) and lengths (m), shank to torso: the nominal ones scaled."""
    return _NOM_MASS * np.asarray(cfg.mass_scale, float), _NOM_LEN * np.asarray(cfg.length_scale, float)


def nominal_com(q: Sequence[float]) -> np.ndarray:
    """The nominal model's COM [x, z] (m) in the foot frame, from joint angles q (rad)."""
    th = np.cumsum(np.asarray(q, dtype=float))
    c, s = np.cos(th), np.sin(th)
    base = np.concatenate([[0.0], np.cumsum(_NOM_LEN * c)[:-1]]), \
        np.concatenate([[0.0], np.cumsum(_NOM_LEN * s)[:-1]])
    x = base[0] + 0.5 * _NOM_LEN * c
    z = base[1] + 0.5 * _NOM_LEN * s
    m = _NOM_MASS
    return np.array([float(m @ x / m.sum()), float(m @ z / m.sum())])


def mit_quantise(x: Sequence[float] | np.ndarray, lo: float, hi: float,
                 bits: int) -> np.ndarray:
    """Encode to the MIT integer and decode back to float.

    x_int = round((x - min)(2^bits - 1)/(max - min)), with x clamped to [min, max] first
    and round half up (floor(v + 0.5)), so the integer lies in [0, 2^bits - 1].
    """
    n = float((1 << bits) - 1)
    span = hi - lo
    out = np.empty(len(x))
    for i, v in enumerate(x):
        v = min(max(float(v), lo), hi)
        out[i] = math.floor((v - lo) * n / span + 0.5) * span / n + lo
    return out


def stance_q(model: mujoco.MjModel, h: float = 0.9, torso: float = math.pi / 2,
             q_guess: Sequence[float] = NOMINAL_Q) -> np.ndarray:
    """Joint angles with x_c = 0, z_c = h and theta3 = torso, by Newton from q_guess."""
    d = mujoco.MjData(model)
    th = np.array([q_guess[0], q_guess[0] + q_guess[1]], dtype=float)
    jac = np.zeros((3, model.nv))
    for _ in range(50):
        q = np.array([th[0], th[1] - th[0], torso - th[1]])
        d.qpos[:] = q
        mujoco.mj_kinematics(model, d)
        mujoco.mj_comPos(model, d)
        c = d.subtree_com[1]
        r = np.array([c[0], c[2] - h])
        if np.max(np.abs(r)) < 1e-13:
            break
        mujoco.mj_jacSubtreeCom(model, d, jac, 1)
        # dq/dtheta: q1 = th1, q2 = th2 - th1, q3 = torso - th2
        dq = np.array([[1.0, 0.0], [-1.0, 1.0], [0.0, -1.0]])
        j = jac[[0, 2], :] @ dq
        th = th - np.linalg.solve(j, r)
    return np.array([th[0], th[1] - th[0], torso - th[1]])


class Plant:
    """MuJoCo TPM with actuation delay, encoder model, pushes and foot/limit checks."""

    def __init__(self, config: PlantConfig | None = None) -> None:
        self.cfg = cfg = config or PlantConfig()
        if cfg.encoder not in ("ideal", "mit"):
            raise ValueError(f"encoder must be 'ideal' or 'mit', got {cfg.encoder!r}")
        self.model = load_model(model_path=cfg.model_path, config=cfg)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self.dt = float(m.opt.timestep)
        self.g = -float(m.opt.gravity[2])
        self.mass = float(m.body_subtreemass[1])
        self.q_lo = m.jnt_range[:, 0].copy()
        self.q_hi = m.jnt_range[:, 1].copy()
        self.tau_max = m.actuator_ctrlrange[:, 1].copy()
        self.gear = m.actuator_gear[:, 0].copy()        # torque_scale: joint torque / command
        self.slope = float(cfg.ground_slope_rad)
        self._cs, self._sn = math.cos(self.slope), math.sin(self.slope)
        self._lo_m = [float(v) + LIMIT_MARGIN_RAD for v in self.q_lo]
        self._hi_m = [float(v) - LIMIT_MARGIN_RAD for v in self.q_hi]
        steps = cfg.actuation_delay_ms * 1e-3 / self.dt
        self.delay_steps = int(round(steps))
        if abs(steps - self.delay_steps) > 1e-9 or self.delay_steps < 0:
            raise ValueError(f"actuation_delay_ms={cfg.actuation_delay_ms} is not a "
                             f"non-negative multiple of the {self.dt * 1e3:g} ms timestep")
        self.body_ids = {n: mujoco.mj_name2id(m, mujoco.mjtObj.mjOBJ_BODY, n) for n in LINKS}
        self.rng = np.random.default_rng(cfg.seed)
        self.pushes: list[PushSpec] = []
        self.fifo: deque[np.ndarray] = deque()
        self.measurement: Measurement | None = None
        self._k = 0
        d = self.data                       # cached views (valid while data lives)
        self._qpos, self._qvel = d.qpos, d.qvel
        self._scom, self._svel, self._samom = d.subtree_com, d.subtree_linvel, d.subtree_angmom

    # ---- state ----
    def reset(self, q: Sequence[float], qd: Sequence[float] = (0.0, 0.0, 0.0),
              tau_fill: Sequence[float] | None = None,
              pushes: Sequence[PushSpec] = ()) -> Measurement:
        d = self.data
        mujoco.mj_resetData(self.model, d)
        d.qpos[:] = _vec3(q, "q")
        d.qvel[:] = _vec3(qd, "qd")
        self._k = 0
        fill = np.zeros(3) if tau_fill is None else _vec3(tau_fill, "tau_fill")
        self.fifo = deque(fill.copy() for _ in range(self.delay_steps))
        for p in pushes:
            if p.body not in self.body_ids:
                raise ValueError(f"push body {p.body!r} not in {LINKS}")
        self.pushes = list(pushes)
        self.rng = np.random.default_rng(self.cfg.seed)
        mujoco.mj_forward(self.model, d)
        self.measurement = self._measure()
        return self.measurement

    @property
    def t(self) -> float:
        return self._k * self.dt

    def _com_state(self) -> tuple[np.ndarray, np.ndarray, float]:
        """COM [x, z], its velocity and L_c (+y) from the current (forwarded) data."""
        mujoco.mj_subtreeVel(self.model, self.data)
        c = self._scom[1]
        v = self._svel[1]
        # subtree_angmom is about the COM in world axes; its y component is the ALIP's +y
        return np.array([c[0], c[2]]), np.array([v[0], v[2]]), float(self._samom[1, 1])

    def _measure(self) -> Measurement:
        q = self._qpos.copy()
        qd = self._qvel.copy()
        com, vel, lc = self._com_state()
        L = lc + self.mass * (com[1] * vel[0] - com[0] * vel[1])
        qd_s = qd
        if self.cfg.velocity_noise_std > 0:
            qd_s = qd + self.rng.normal(0.0, self.cfg.velocity_noise_std, 3)
        if self.cfg.encoder == "mit":
            q_s = mit_quantise(q, *MIT_P_RANGE, MIT_P_BITS)
            qd_s = mit_quantise(qd_s, *MIT_V_RANGE, MIT_V_BITS)
        else:
            q_s = q
        q1, q2, q3 = float(q[0]), float(q[1]), float(q[2])
        lo, hi = self._lo_m, self._hi_m
        limit = np.array([q1 < lo[0] or q1 > hi[0], q2 < lo[1] or q2 > hi[1],
                          q3 < lo[2] or q3 > hi[2]])
        # World frame (gravity) quantities: the torso's elevation includes the slope.
        return Measurement(t=self._k * self.dt, q=q_s, qd=qd_s, q_true=q, qd_true=qd,
                           com=com, com_vel=vel, torso=q1 + q2 + q3 + self.slope, lc=lc,
                           L=float(L), limit_hit=limit, branch_flip=q2 <= 0.0,
                           com_model=nominal_com(q))

    # ---- stepping ----
    def push_force_at(self, t: float) -> dict[str, float]:
        """Horizontal force per body for a step starting at time t."""
        out: dict[str, float] = {}
        eps = 1e-9
        for p in self.pushes:
            if p.t_s - eps <= t < p.t_s + p.duration_s - eps:
                out[p.body] = out.get(p.body, 0.0) + p.force_n
        return out

    def step(self, tau: Sequence[float]) -> tuple[StepReport, Measurement]:
        d = self.data
        cmd = np.array(tau, dtype=float)
        if cmd.shape != (3,) or not np.isfinite(cmd).all():
            raise ValueError(f"tau must be 3 finite numbers, got {tau!r}")
        if self.delay_steps:
            self.fifo.append(cmd)
            cmd = self.fifo.popleft()
        applied = np.minimum(np.maximum(cmd, -self.tau_max), self.tau_max)
        d.ctrl[:] = applied
        f_push = 0.0
        if self.pushes:
            d.xfrc_applied[:] = 0.0
            for body, fx in self.push_force_at(self.t).items():
                d.xfrc_applied[self.body_ids[body], 0] = fx
                f_push += fx
        if self.measurement is None:
            raise RuntimeError("Plant.step before Plant.reset")
        v0x, v0z = self.measurement.com_vel
        mujoco.mj_step(self.model, d)
        # Joint friction (and a limit stop) at the ankle acts between foot and shank too.
        ankle_extra = float(d.qfrc_constraint[0])
        self._k += 1
        if f_push:
            d.xfrc_applied[:] = 0.0
        mujoco.mj_forward(self.model, d)      # RK4 leaves derived fields of its last stage
        meas = self._measure()
        m, dt, cfg = self.mass, self.dt, self.cfg
        fxw = m * (meas.com_vel[0] - v0x) / dt - f_push
        fzw = m * ((meas.com_vel[1] - v0z) / dt + self.g)
        # Foot frame: along the (tilted) ground and normal to it.
        fx = self._cs * fxw + self._sn * fzw
        fz = -self._sn * fxw + self._cs * fzw
        applied = applied * self.gear
        ta = abs(float(applied[0]) + ankle_extra)
        lifted = fz < -cfg.foot_tol_n
        tipped = lifted or ta > cfg.d_max * fz + cfg.foot_tol_nm
        slipped = abs(fx) > cfg.mu * fz + cfg.foot_tol_n
        self.measurement = meas
        return StepReport(tau_applied=applied, push_force=f_push,
                          f_ground=np.array([fx, fz]), tipped=bool(tipped),
                          slipped=bool(slipped), lifted=bool(lifted)), meas


_ROW_FIELDS = ("t", "q", "qd", "q_meas", "qd_meas", "com", "com_vel", "com_model", "torso",
               "lc_plant",
               "L_plant", "limit_hit", "branch_flip", "tau", "tau_applied", "f_ground",
               "tipped", "slipped", "lifted", "push_force", "h_ref", "torso_ref", "mode",
               "faults", "mpc_code", "mpc_iters", "mpc_grad_norm", "mpc_solved", "solve_us",
               "alip", "plan", "com_ctrl", "lc", "est", "foot_scale")
_INT_FIELDS = ("mode", "faults", "mpc_code", "mpc_iters")


@dataclass
class Recorder:
    """Accumulates the per-tick rows of run.npz (see the module docstring)."""
    rows: list[tuple] = field(default_factory=list)

    def append(self, meas: Measurement, out: Any, report: StepReport,
               h_ref: float, torso_ref: float) -> None:
        """One tick: state at t (meas), controller output (a StepOutput), the step report."""
        g = getattr
        self.rows.append((
            meas.t, meas.q_true, meas.qd_true, meas.q, meas.qd, meas.com, meas.com_vel,
            meas.com_model, meas.torso, meas.lc, meas.L, meas.limit_hit, meas.branch_flip,
            np.array(out.tau, dtype=float), report.tau_applied, report.f_ground,
            report.tipped, report.slipped, report.lifted, report.push_force, float(h_ref),
            float(torso_ref), int(g(out, "mode", 0)), int(g(out, "faults", 0)),
            int(g(out, "mpc_code", 0)), int(g(out, "mpc_iters", 0)),
            float(g(out, "mpc_grad_norm", 0.0)), bool(g(out, "mpc_solved", False)),
            float(g(out, "solve_us", 0.0)), np.array(g(out, "alip", (0.0, 0.0)), dtype=float),
            np.array(g(out, "plan", (0.0, 0.0)), dtype=float),
            np.array(g(out, "com", (0.0, 0.0)), dtype=float), float(g(out, "lc", 0.0)),
            np.array(g(out, "est", (0.0, 0.0, 0.0, 1.0)), dtype=float),
            float(g(out, "foot_scale", 1.0))))

    def arrays(self, plant: Plant | None = None) -> dict[str, np.ndarray]:
        cols = list(zip(*self.rows)) if self.rows else [()] * len(_ROW_FIELDS)
        a = {}
        for name, col in zip(_ROW_FIELDS, cols):
            a[name] = np.array(col, dtype=np.int64 if name in _INT_FIELDS else None)
        if plant is not None:
            c = plant.cfg
            a.update(dt=np.array(plant.dt), mass=np.array(plant.mass), g=np.array(plant.g),
                     mu=np.array(c.mu), d_max=np.array(c.d_max), tau_max=plant.tau_max.copy(),
                     q_lo=plant.q_lo.copy(), q_hi=plant.q_hi.copy(),
                     mass_scale=_vec3(c.mass_scale, "mass_scale"),
                     length_scale=_vec3(c.length_scale, "length_scale"),
                     actuation_delay_ms=np.array(float(c.actuation_delay_ms)),
                     payload_kg=np.array(float(c.payload_kg)),
                     com_offset=_vec3(c.com_offset, "com_offset"),
                     torque_scale=_vec3(c.torque_scale, "torque_scale"),
                     joint_friction_nm=_vec3(c.joint_friction_nm, "joint_friction_nm"),
                     ground_slope_rad=np.array(float(c.ground_slope_rad)),
                     mismatch=np.array(bool(mismatched_keys(c))),
                     encoder=np.array(c.encoder), seed=np.array(int(c.seed)))
        return a

    def save(self, path: str | Path, plant: Plant | None = None) -> Path:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(path, **self.arrays(plant))
        return path
