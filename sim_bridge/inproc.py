"""In-process transport: the firmware core's shared library, called through ctypes.

The embedded default for quick runs and Monte Carlo: no network, same C code as the
firmware host build and the MCU builds.
"""
from __future__ import annotations

import time

import numpy as np

from .core import Controller
from .transport import ControllerSettings, StepInput, StepOutput


class InprocTransport:
    def __init__(self, settings: ControllerSettings | None = None):
        self.ctrl: Controller | None = None
        self.reset(settings or ControllerSettings())

    def reset(self, settings: ControllerSettings) -> None:
        """A fresh core with the nominal model (whatever tell_model gave the last one)."""
        self.settings = settings
        self.ctrl = Controller(precision=settings.precision, solver=settings.solver,
                               horizon=settings.horizon,
                               mpc_period_ticks=settings.mpc_period_ticks)

    def tell_model(self, mass_kg, length_m) -> None:
        """Set the core's link masses (kg) and lengths (m), shank to torso, and re-initialise
        it (the core's configuration check applies: a bad value raises ValueError)."""
        assert self.ctrl is not None
        for j in range(3):
            self.ctrl.set(f"model_mass{j}", float(mass_kg[j]))
            self.ctrl.set(f"model_len{j}", float(length_m[j]))

    def step(self, inp: StepInput) -> StepOutput:
        t0 = time.perf_counter_ns()
        o = self.ctrl.step(inp.seq, int(round(inp.t_s * 1e6)), inp.q, inp.qd, inp.h_ref,
                           inp.torso_ref, inp.enable)
        dt_us = (time.perf_counter_ns() - t0) * 1e-3
        return StepOutput(tau=np.array(o.tau[:]), mode=o.mode, faults=o.faults,
                          mpc_code=o.mpc_code, mpc_iters=o.mpc_iters,
                          mpc_grad_norm=float(o.mpc_grad_norm), mpc_solved=bool(o.mpc_solved),
                          solve_us=dt_us, alip=np.array(o.alip[:]), plan=np.array(o.plan[:]),
                          com=np.array(o.com[:]), lc=float(o.lc), est=np.array(o.est[:]),
                          foot_scale=float(o.foot_scale))

    def close(self) -> None:
        self.ctrl = None
