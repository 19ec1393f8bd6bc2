"""Controller transport interface: how the bench talks to the firmware.

The in-process transport (sim_bridge.inproc) calls the C core through ctypes; the HIL
transports (LCM, CAN) talk to the firmware host process. All give the same data.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np


@dataclass
class ControllerSettings:
    """Run-time controller options a scenario may set ([controller] table)."""
    solver: str = "newton"          # "newton" or "ngd"
    horizon: int = 20               # MPC windows of 0.05 s
    mpc_period_ticks: int = 1       # re-solve the MPC every N 1 ms ticks
    precision: str = "double"       # which shared library: "float" or "double"


@dataclass
class StepInput:
    t_s: float                      # time stamp (s)
    seq: int                        # sequence number, +1 per tick
    q: np.ndarray                   # (3,) joint angles (rad), STYLEGUIDE convention
    qd: np.ndarray                  # (3,) joint velocities (rad/s)
    h_ref: float = 0.9              # COM height reference (m)
    torso_ref: float = np.pi / 2    # torso absolute angle reference (rad)
    enable: bool = True             # request BALANCE (False: STANDBY)


@dataclass
class StepOutput:
    tau: np.ndarray                 # (3,) joint torques (N m)
    mode: int = 0                   # controller mode (bc_mode_t)
    faults: int = 0                 # latched fault bit mask
    mpc_code: int = 0               # seed break code of the last MPC solve
    mpc_iters: int = 0
    mpc_grad_norm: float = 0.0
    mpc_solved: bool = False        # an MPC solve ran in this tick
    solve_us: float = 0.0           # wall time of the controller step (us), host only
    alip: np.ndarray = field(default_factory=lambda: np.zeros(2))   # measured [x_c, L]
    plan: np.ndarray = field(default_factory=lambda: np.zeros(2))   # planned [L_c, u_a]
    com: np.ndarray = field(default_factory=lambda: np.zeros(2))    # measured [x_c, z_c] (m)
    lc: float = 0.0                 # measured centroidal angular momentum (kg m^2/s)
    # offset-free estimator: ALIP disturbance (N m), torso offset (rad), height-task
    # integral (m/s^2), load scale; and the fraction of the foot the ID-QP used
    est: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))
    foot_scale: float = 1.0


class Transport(Protocol):
    def reset(self, settings: ControllerSettings) -> None: ...
    def step(self, inp: StepInput) -> StepOutput: ...
    def close(self) -> None: ...
