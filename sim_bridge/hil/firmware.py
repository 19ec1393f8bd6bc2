"""The firmware host process (build/host/bc_fw) and its lifecycle, shared by the LCM and
CAN transports: start with the run's settings, wait for "bc_fw: ready", stop with its JSON
summary, or kill it (fault injection); and the sim-side faults on the firmware and the
sensor. Imports only sim_bridge.hil.options and .proc of the package."""
from __future__ import annotations

import json
import signal
import subprocess
import threading
from pathlib import Path
from typing import Any

import numpy as np

from ..transport import ControllerSettings
from .options import HilOptions
from .proc import die_with_parent

REPO = Path(__file__).resolve().parents[2]
DEFAULT_FIRMWARE = REPO / "build" / "host" / "bc_fw"


def firmware_path(opts: HilOptions, settings: ControllerSettings) -> Path:
    if opts.firmware is not None:
        return Path(opts.firmware)
    if settings.precision == "float":
        return REPO / "build" / "host" / "float" / "bc_fw"
    return DEFAULT_FIRMWARE


class FirmwareProcess:
    """The bc_fw child process: started with the run's settings, stopped with SIGTERM (its
    JSON summary is then its last stdout line), or killed (fault injection)."""

    def __init__(self, args: list[str]):
        self.args = args
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True,
                                     preexec_fn=die_with_parent)
        self.ready = threading.Event()
        self.stderr_lines: list[str] = []
        self._t = threading.Thread(target=self._read_stderr, daemon=True)
        self._t.start()
        self.summary: dict[str, Any] | None = None
        self.killed = False

    def _read_stderr(self) -> None:
        assert self.proc.stderr is not None
        for line in self.proc.stderr:
            self.stderr_lines.append(line.rstrip("\n"))
            if "bc_fw: ready" in line:
                self.ready.set()
        self.ready.set()  # also on exit, so a waiter does not hang

    def wait_ready(self, timeout_s: float) -> None:
        if not self.ready.wait(timeout_s) or self.proc.poll() is not None:
            raise RuntimeError(f"firmware did not start: {' '.join(self.args)}\n"
                               + "\n".join(self.stderr_lines[-20:]))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        """SIGKILL: no exit frames, no summary (a crashed firmware)."""
        if self.alive():
            self.proc.kill()
        self.killed = True
        self.proc.wait()

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any] | None:
        if self.alive():
            self.proc.send_signal(signal.SIGTERM)
        try:
            out, _ = self.proc.communicate(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.proc.kill()
            out, _ = self.proc.communicate()
        for line in reversed((out or "").splitlines()):
            if line.startswith("{"):
                try:
                    self.summary = json.loads(line)
                except json.JSONDecodeError:
                    pass
                break
        return self.summary


def firmware_args(exe: Path, transport: str, opts: HilOptions,
                  settings: ControllerSettings) -> list[str]:
    a = [str(exe), "--transport", transport, "--mode", opts.mode,
         "--solver", settings.solver, "--horizon", str(settings.horizon),
         "--mpc-period", str(settings.mpc_period_ticks), "--idle-exit-s", "120"]
    if opts.mode == "realtime" and opts.rt_priority > 0:
        a += ["--rt-priority", str(min(opts.rt_priority + 1, 99))]
    if transport == "lcm":
        a += ["--lcm-url", opts.lcm_url, "--channel-prefix", opts.channel_prefix]
    else:
        a += ["--can-if", opts.can_if]
    return a


class FirmwareHost:
    """The firmware-process lifecycle shared by the LCM and CAN transports: one bc_fw per
    run (or an attached one, kept across runs), started after the transport's own
    per-run set-up and stopped with its JSON summary kept."""

    transport_name = ""            # "lcm" or "can": bc_fw's --transport
    opts: HilOptions
    settings: ControllerSettings

    def _host_init(self, settings: ControllerSettings, opts: HilOptions) -> None:
        self.opts = opts
        self.settings = settings
        self.fw: FirmwareProcess | None = None
        self.fw_summary: dict[str, Any] | None = None
        self._stepped = True

    def _keep_run(self, settings: ControllerSettings) -> bool:
        """True when the current firmware (attached, or started and not yet stepped)
        serves the next run as it is."""
        self.settings = settings
        return not self._stepped and (self.fw is not None or self.opts.attach)

    def _start_fw(self, settings: ControllerSettings) -> None:
        if not self.opts.attach:
            exe = firmware_path(self.opts, settings)
            if not exe.exists():
                raise FileNotFoundError(f"{exe} is missing: run `make bc_fw`")
            self.fw = FirmwareProcess(firmware_args(exe, self.transport_name, self.opts,
                                                    settings))
            self.fw.wait_ready(self.opts.start_timeout_s)

    def _stop_fw(self) -> None:
        if self.fw is not None:
            s = self.fw.stop()
            if s is not None:
                self.fw_summary = s
            self.fw = None
            self._after_fw_stop()

    def _after_fw_stop(self) -> None:
        """Hook: what a transport collects once its firmware has exited."""

    def _begin_step(self, t_s: float) -> None:
        """How every transport's tick starts: a firmware for a run not yet reset (the
        transport's reset), the step count (self.steps, reset with each run), the kill
        fault."""
        if self.fw is None and not self.opts.attach:
            self.reset(self.settings)          # type: ignore[attr-defined]
        self._stepped = True
        self.steps += 1                        # type: ignore[attr-defined]
        self._maybe_kill(t_s)

    # Sim-side faults on the firmware and the sensor; self.killed_at and self.frozen are
    # reset with each run (the transports' _init_run).
    def _maybe_kill(self, t_s: float) -> None:
        k = self.opts.faults.kill_firmware_at
        if k is not None and self.killed_at is None and t_s + 1e-12 >= k and self.fw:
            self.fw.kill()
            self.killed_at = t_s

    def _sensed(self, q: Any, qd: Any, t_s: float) -> tuple[np.ndarray, np.ndarray]:
        """The joint state the firmware is sent: the plant's, or frozen from
        faults.freeze_sensor_at on."""
        q, qd = np.asarray(q, float), np.asarray(qd, float)
        fz = self.opts.faults.freeze_sensor_at
        if fz is not None and t_s + 1e-12 >= fz:
            if self.frozen is None:
                self.frozen = (q.copy(), qd.copy())
            q, qd = self.frozen
        return q, qd


