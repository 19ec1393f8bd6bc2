"""HIL bench (SPEC 8): the MuJoCo host plays the robot for the firmware host process.

    python -m sim_bridge hil SCENARIO.toml --transport lcm|can [--mode lockstep|realtime]
        [--firmware PATH | --attach] [--out DIR] [--duration S] [--run-index I]
        [--timeout-ms MS] [--motor-timeout-ms MS] [--rt-priority N]
        [--lcm-log FILE | --can-log FILE] [fault options]
    python -m sim_bridge hil replay LOG [--scenario SCN] [--out DIR]   (sim_bridge.hil_replay)

- LCM: publishes tpm.joint_state_t (seq, utime) and tpm.reference_t, receives
  tpm.joint_command_t and tpm.controller_status_t (sim_bridge.hil_lcm).
- CAN: emulates the three MIT motor drivers on SocketCAN (sim_bridge.hil_can): replies
  (quantised with the DBC ranges through cantools) to every command, zero torque when
  commands stop for longer than the driver timeout.
- Lock-step: each 1 ms step sends the state and waits for the command with the matching
  seq (or, on CAN, the three motor commands); a wait longer than --timeout-ms is counted,
  and the motors then hold the last torque until their own timeout, then go to zero.
- Real-time: the bench steps on the wall clock (absolute 1 ms deadlines) and the firmware
  runs its own 1 kHz loop; the bench reports round-trip latency percentiles, tick jitter,
  deadline misses and stale-command holds; the firmware's JSON (counters, its deadline
  misses, its wake-up lateness) is added under "hil" -> "firmware".
  --rt-priority N puts the bench's loop at SCHED_FIFO N and the firmware at N + 1 (when
  permitted). "realtime_premise" says whether both sides kept their 1 ms ticks (worst
  stall under half the core's watchdog): a run where the platform stalled longer tests
  the machine, not the controller (docs/hil.md).
- Logs: --lcm-log FILE records the run with lcm-logger (all channels, plus the bench's own
  per-tick record on <prefix>BENCH); --can-log FILE (default DIR/candump.log with --out)
  writes the CAN frames in candump -l format and the JSON gets "can_bus_load".
  `hil replay LOG` rebuilds run.npz, run.json and the plots from an LCM log.

The run goes through `sim_bridge.runner.run_scenario`, so the JSON, run.npz and plots are
those of `python -m sim_bridge run`, plus a "hil" section. The last stdout line is the JSON.

Fault injection (applied to what the bench sends; seeded by --fault-seed):
    --drop RATE  --duplicate RATE  --reorder RATE  --bitflip RATE   per message / frame
    --delay-ms MS  --jitter-ms MS     extra send delay (real-time mode; + U(0, jitter))
    --freeze-sensor-at S              joint readings stuck from t = S on (stuck sensor)
    --kill-firmware-at S              SIGKILL the firmware process at t = S
"""
from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .transport import ControllerSettings, StepInput

REPO = Path(__file__).resolve().parent.parent
DEFAULT_FIRMWARE = REPO / "build" / "host" / "bc_fw"
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


@dataclass
class Faults:
    """Transport-level fault injection (rates are per message or frame)."""
    drop: float = 0.0
    duplicate: float = 0.0
    reorder: float = 0.0
    bitflip: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    freeze_sensor_at: float | None = None
    kill_firmware_at: float | None = None
    seed: int = 0

    def any(self) -> bool:
        return bool(self.drop or self.duplicate or self.reorder or self.bitflip
                    or self.delay_ms or self.jitter_ms or self.freeze_sensor_at is not None
                    or self.kill_firmware_at is not None)


@dataclass
class HilOptions:
    mode: str = "lockstep"                 # "lockstep" or "realtime"
    firmware: Path | None = None           # None: build/host/bc_fw (or float/bc_fw)
    attach: bool = False                   # use a firmware that is already running
    lcm_url: str = LCM_URL
    channel_prefix: str = "TPM_"
    can_if: str = "vcan0"
    timeout_ms: float | None = None        # lock-step wait for one command; None: 250 ms
                                           # on LCM, 2 s on CAN (QEMU TCG stalls)
    motor_timeout_ms: float = 20.0         # drivers hold the last torque this long, then 0
    start_timeout_s: float = 20.0          # firmware start-up (the VM is slow)
    faults: Faults = field(default_factory=Faults)
    rt_priority: int = 0                   # real-time: bench SCHED_FIFO N, firmware N + 1
    lcm_log: Path | None = None            # record the LCM run with lcm-logger
    can_log: Path | None = None            # write the CAN frames (candump -l format)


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
                                     stderr=subprocess.PIPE, text=True)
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


class MotorHold:
    """What a motor driver applies: the last command, for at most `timeout_ms`, then zero
    (lock-step counts time in 1 ms steps, real-time on the wall clock)."""

    def __init__(self, timeout_ms: float):
        self.timeout_ms = timeout_ms
        self.tau = np.zeros(3)
        self.last_ms: float | None = None
        self.holds = 0           # ticks that used a held (not fresh) command
        self.zero_ticks = 0      # ticks at zero torque because of the timeout

    def fresh(self, tau: np.ndarray, now_ms: float) -> np.ndarray:
        self.tau = np.array(tau, dtype=float)
        self.last_ms = now_ms
        return self.tau.copy()

    def stale(self, now_ms: float) -> np.ndarray:
        if self.last_ms is None or now_ms - self.last_ms > self.timeout_ms:
            self.zero_ticks += 1
            return np.zeros(3)
        self.holds += 1
        return self.tau.copy()


class FaultInjector:
    """Per-message faults on the bench's outgoing stream. `send(items)` takes the encoded
    payloads of one tick and returns what goes on the wire now (after drop, duplicate,
    reorder, bit flips and delay)."""

    def __init__(self, f: Faults):
        self.f = f
        self.rng = np.random.default_rng(f.seed)
        self.held: list[Any] = []          # reorder: held back until after the next one
        self.delayed: list[tuple[float, int, Any]] = []
        self.n = dict(dropped=0, duplicated=0, reordered=0, bitflipped=0, delayed=0)
        self._k = 0

    def flip(self, data: bytes) -> bytes:
        b = bytearray(data)
        if b:
            i = int(self.rng.integers(0, len(b) * 8))
            b[i // 8] ^= 1 << (i % 8)
        return bytes(b)

    def process(self, item: Any, now_s: float, flip=None) -> list[Any]:
        f = self.f
        out: list[Any] = []
        if f.drop and self.rng.random() < f.drop:
            self.n["dropped"] += 1
            return self._release(now_s)
        if f.bitflip and flip is not None and self.rng.random() < f.bitflip:
            item = flip(item)
            self.n["bitflipped"] += 1
        items = [item]
        if f.duplicate and self.rng.random() < f.duplicate:
            items.append(item)
            self.n["duplicated"] += 1
        if f.reorder and self.rng.random() < f.reorder and not self.held:
            self.held = items
            self.n["reordered"] += 1
            return self._release(now_s)
        items += self.held
        self.held = []
        for it in items:
            d = f.delay_ms + (self.rng.uniform(0, f.jitter_ms) if f.jitter_ms else 0.0)
            if d > 0:
                self._k += 1
                self.delayed.append((now_s + d * 1e-3, self._k, it))
                self.n["delayed"] += 1
            else:
                out.append(it)
        return self._release(now_s) + out

    def _release(self, now_s: float) -> list[Any]:
        if not self.delayed:
            return []
        due = sorted(x for x in self.delayed if x[0] <= now_s)
        self.delayed = [x for x in self.delayed if x[0] > now_s]
        return [x[2] for x in due]


def percentiles(x: list[float] | np.ndarray) -> dict[str, float | None]:
    a = np.asarray(x, dtype=float)
    if a.size == 0:
        return {"n": 0, "p50": None, "p90": None, "p99": None, "p999": None, "max": None}
    return {"n": int(a.size), "p50": float(np.percentile(a, 50)),
            "p90": float(np.percentile(a, 90)), "p99": float(np.percentile(a, 99)),
            "p999": float(np.percentile(a, 99.9)), "max": float(a.max())}


class WallClock:
    """Absolute 1 ms deadlines for the bench side of a real-time run."""

    def __init__(self, period_s: float = 1e-3):
        self.period = period_s
        self.t0: float | None = None
        self.k = 0
        self.misses = 0
        self.late_us: list[float] = []

    def wait(self) -> None:
        now = time.perf_counter()
        if self.t0 is None:
            self.t0 = now
        deadline = self.t0 + self.k * self.period
        if now < deadline:
            # sleep most of the way, spin the last 0.2 ms (Python's sleep is coarse)
            if deadline - now > 3e-4:
                time.sleep(deadline - now - 2e-4)
            while time.perf_counter() < deadline:
                pass
            now = time.perf_counter()
        late = now - deadline
        self.late_us.append(late * 1e6)
        if late > self.period:
            self.misses += 1
            if late > 50 * self.period:   # far behind: re-base instead of bursting
                self.t0 = now - self.k * self.period
        self.k += 1


class RtScheduling:
    """SCHED_FIFO for the bench process during a real-time run (restored on exit).
    status: "off" (not asked), "fifo N", or the reason it was refused."""

    def __init__(self, prio: int):
        self.prio = prio
        self.status = "off"
        self._old: tuple[int, int] | None = None

    def __enter__(self) -> "RtScheduling":
        if self.prio > 0:
            try:
                self._old = (os.sched_getscheduler(0), os.sched_getparam(0).sched_priority)
                os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(self.prio))
                self.status = f"fifo {self.prio}"
            except (OSError, AttributeError) as e:
                self._old = None
                self.status = f"refused: {e}"
        return self

    def __exit__(self, *exc) -> None:
        if self._old is not None:
            try:
                os.sched_setscheduler(0, self._old[0], os.sched_param(self._old[1]))
            except OSError:
                pass
            self._old = None


@contextlib.contextmanager
def no_gc_pauses(active: bool) -> Iterator[None]:
    """Real-time runs: collect once, freeze what exists and disable the cyclic collector,
    so no generation-2 collection (tens of ms on the bench's heap) lands inside a 1 ms
    tick. A 30 s run's rows are acyclic and freed by reference counting."""
    if not active:
        yield
        return
    was = gc.isenabled()
    gc.collect()
    gc.freeze()
    gc.disable()
    try:
        yield
    finally:
        gc.unfreeze()
        if was:
            gc.enable()


def realtime_premise(bench_late_us: list[float] | np.ndarray,
                     fw: dict[str, Any] | None) -> dict[str, Any]:
    """Did the platform keep both 1 kHz loops going? Each side's worst tick lateness against
    half the core's watchdog: a stall that long leaves too little of the watchdog for the
    faults under test (injected delay, runs of dropped messages), and a stall longer than
    the watchdog trips it whatever the controller does. A run without the premise says
    nothing about the controller. Equal stalls on both sides at once are the whole machine
    (a VM) being paused, not our scheduling."""
    watchdog = float((fw or {}).get("watchdog_us") or 20000.0)
    limit = 0.5 * watchdog
    b = float(np.max(bench_late_us)) if len(bench_late_us) else 0.0
    rt = (fw or {}).get("realtime") or {}
    f = (rt.get("wake_late_us") or {}).get("max")
    held = b < limit and f is not None and float(f) < limit
    return {"watchdog_us": watchdog, "limit_us": limit, "bench_late_max_us": b,
            "firmware_late_max_us": None if f is None else float(f), "held": bool(held)}


def make_transport(name: str, settings: ControllerSettings | None = None,
                   opts: HilOptions | None = None):
    """The "lcm" or "can" HIL transport (runner.make_transport calls this)."""
    settings = settings or ControllerSettings()
    opts = opts or HilOptions()
    if opts.timeout_ms is None:
        opts.timeout_ms = 250.0 if name == "lcm" else 2000.0
    if name == "lcm":
        from .hil_lcm import LcmTransport
        return LcmTransport(settings, opts)
    if name == "can":
        from .hil_can import CanTransport
        return CanTransport(settings, opts)
    raise ValueError(f"unknown HIL transport {name!r} (lcm or can)")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge hil", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", type=Path)
    ap.add_argument("--transport", required=True, choices=("lcm", "can"))
    ap.add_argument("--mode", default="lockstep", choices=("lockstep", "realtime"))
    ap.add_argument("--firmware", type=Path, default=None,
                    help="bc_fw executable (default build/host/bc_fw)")
    ap.add_argument("--attach", action="store_true",
                    help="use an already running bc_fw (one run per firmware start)")
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--duration", type=float, default=None, metavar="S")
    ap.add_argument("--run-index", type=int, default=0)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--lcm-url", default=LCM_URL)
    ap.add_argument("--can-if", default="vcan0")
    ap.add_argument("--timeout-ms", type=float, default=None,
                    help="lock-step: longest wait for one command (default 250 on LCM, "
                         "2000 on CAN)")
    ap.add_argument("--motor-timeout-ms", type=float, default=20.0)
    ap.add_argument("--drop", type=float, default=0.0, metavar="RATE")
    ap.add_argument("--duplicate", type=float, default=0.0, metavar="RATE")
    ap.add_argument("--reorder", type=float, default=0.0, metavar="RATE")
    ap.add_argument("--bitflip", type=float, default=0.0, metavar="RATE")
    ap.add_argument("--delay-ms", type=float, default=0.0)
    ap.add_argument("--jitter-ms", type=float, default=0.0)
    ap.add_argument("--freeze-sensor-at", type=float, default=None, metavar="S")
    ap.add_argument("--kill-firmware-at", type=float, default=None, metavar="S")
    ap.add_argument("--fault-seed", type=int, default=0)
    ap.add_argument("--rt-priority", type=int, default=0, metavar="N",
                    help="real-time: SCHED_FIFO N for the bench, N + 1 for the firmware "
                         "(needs CAP_SYS_NICE; 0 = normal scheduling)")
    ap.add_argument("--lcm-log", type=Path, default=None, metavar="FILE",
                    help="LCM: record the run with lcm-logger (replay: hil replay FILE)")
    ap.add_argument("--can-log", type=Path, default=None, metavar="FILE",
                    help="CAN: candump -l format frame log (default DIR/candump.log)")
    return ap


def main(argv: list[str]) -> int:
    if argv and argv[0] == "replay":
        from .hil_replay import main as replay_main
        return replay_main(argv[1:])
    a = _parser().parse_args(argv)
    from .runner import json_dumps, load_scenario, run_scenario
    from .scenario import ScenarioError
    if not 0 <= a.rt_priority <= 98:
        print("sim_bridge hil: --rt-priority must be in 0..98", file=sys.stderr)
        return 2
    for name in ("drop", "duplicate", "reorder", "bitflip"):
        if not 0.0 <= getattr(a, name) <= 1.0:
            print(f"sim_bridge hil: --{name} must be a rate in [0, 1]", file=sys.stderr)
            return 2
    try:
        scn = load_scenario(a.scenario, a.duration)
    except (ScenarioError, FileNotFoundError) as e:
        print(f"sim_bridge hil: error: {e}", file=sys.stderr)
        return 2
    faults = Faults(drop=a.drop, duplicate=a.duplicate, reorder=a.reorder, bitflip=a.bitflip,
                    delay_ms=a.delay_ms, jitter_ms=a.jitter_ms,
                    freeze_sensor_at=a.freeze_sensor_at,
                    kill_firmware_at=a.kill_firmware_at, seed=a.fault_seed)
    opts = HilOptions(mode=a.mode, firmware=a.firmware, attach=a.attach, lcm_url=a.lcm_url,
                      can_if=a.can_if, timeout_ms=a.timeout_ms,
                      motor_timeout_ms=a.motor_timeout_ms, faults=faults,
                      rt_priority=a.rt_priority, lcm_log=a.lcm_log, can_log=a.can_log)
    if a.transport == "can" and opts.can_log is None and a.out is not None:
        opts.can_log = Path(a.out) / "candump.log"
    for f in (opts.lcm_log, opts.can_log):
        if f is not None:
            Path(f).parent.mkdir(parents=True, exist_ok=True)
    tr = make_transport(a.transport, scn.controller, opts)
    rts = RtScheduling(a.rt_priority if a.mode == "realtime" else 0)
    try:
        with rts, no_gc_pauses(a.mode == "realtime"):
            result = run_scenario(scn, a.run_index, tr, a.out, plots=not a.no_plots,
                                  seed=a.seed)
    finally:
        tr.close()
    result["hil"] = tr.report()
    result["hil"]["rt_scheduling"] = rts.status
    if a.out is not None:
        (Path(a.out) / "run.json").write_text(json_dumps(result, indent=2) + "\n")
    print(json_dumps(result))
    return 0
