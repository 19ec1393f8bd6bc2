"""Processor-in-the-loop bench (docs/pil.md): the controller runs on the emulated
Cortex-M4F (QEMU mps2-an386, float32; firmware/board/pil_main.c), SysTick ISR plus a
background MPC task, and talks the MIT CAN protocol of firmware/msg as SLCAN lines over
UART0. QEMU connects UART0 to a TCP socket (`-serial tcp:...,server=on,wait=on`); the bench
opens it with python-can's `slcan` interface (`socket://127.0.0.1:PORT`, through pyserial)
and plays the three MIT motor drivers exactly as the CAN HIL bench does
(sim_bridge.hil.can_transport.CanTransport: replies, special frames, torque hold).

    python -m sim_bridge run SCENARIO.toml --transport pil [--out DIR]

Lock-step and deterministic: QEMU runs with `-icount shift=3,sleep=off` (8 ns of emulated
time per instruction, decoupled from the host), and the firmware stops its clock while it
exchanges frames with the bench, so two runs of a scenario are the same instruction for
instruction. The firmware times itself with SysTick (25 MHz counts) and sends the counts
each tick in a PIL-only timing frame (ID 0x7E0, layout in pil_main.c); `report()` turns
them into the run JSON's "pil" object: ISR and MPC times, deadline misses, ISR overruns,
the plan's age in ticks, plus the firmware's own end-of-run summary (stack peak,
counters). With the QEMU plugin (tools/qemu_plugin, default when built) the same run also
gives cycles per interrupt and per MPC task in the plugin's Cortex-M4 cycle model, the
lock-step exchange taken out (the firmware's "hold" region); the plugin does not change
the emulated timing (its counts are identical with and without -icount on code without
MMIO, and the measured regions have none).
"""
from __future__ import annotations

import json
import socket
import subprocess
import tempfile
import threading
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .hil.can_transport import CanTransport
from .hil.clock import percentiles
from .hil.options import HilOptions
from .hil.proc import die_with_parent
from .transport import ControllerSettings

REPO = Path(__file__).resolve().parent.parent
PIL_ELF = REPO / "build" / "cross" / "pil-an386" / "bc_pil.elf"
PLUGIN = REPO / "build" / "cross" / "tools" / "libinsn_count.so"
BUDGETS = REPO / "budgets" / "wcet_budgets.json"
CPU_HZ = 168_000_000             # the STM32F405's clock: the SPEC's cycle budgets
PLUGIN_REFILL = 3                # the plugin's default taken-branch refill (cycles)
QEMU = "qemu-system-arm"
MACHINE = "mps2-an386"
ID_TIMING = 0x7E0
CLOCK_HZ = 25_000_000            # SysTick counts per second (CLKSOURCE = core)
TICK_COUNTS = 25_000             # counts per 1 ms tick
FLAG_MISS, FLAG_NO_INPUT, FLAG_OVERRUN = 1, 2, 4
# What the image runs (bc_ctrl_cfg_default in pil_main.c): no run-time options.
IMAGE_SETTINGS = ControllerSettings(solver="newton", horizon=20, mpc_period_ticks=1,
                                    precision="float")


class PilUnavailable(RuntimeError):
    """The PIL bench cannot run here (no image, no QEMU, settings the image lacks)."""


@dataclass
class PilOptions:
    elf: Path = PIL_ELF
    icount_shift: int = 3               # 2**shift ns of emulated time per instruction
    timeout_ms: float = 5000.0          # lock-step wait for one tick's commands
    start_timeout_s: float = 20.0       # QEMU listening, first frames
    qemu: str = QEMU
    plugin: Path | None = PLUGIN        # cycle model; None (or not built): no cycles


def decode_timing(data: bytes) -> tuple[int, int, int, int]:
    """(isr counts, mpc counts, flags, tick number) of a timing frame (pil_main.c)."""
    if len(data) != 8:
        raise ValueError(f"timing frame of {len(data)} bytes, not 8")
    return (data[0] << 8 | data[1], data[2] << 16 | data[3] << 8 | data[4], data[5],
            data[6] << 8 | data[7])


def read_regions(path: Path) -> dict[str, np.ndarray]:
    """The plugin's records by region: rows (instructions, cycles, taken branches)."""
    out: dict[str, list[tuple[int, int, int]]] = {}
    for line in Path(path).read_text().splitlines():
        p = line.split()
        if len(p) == 5:
            out.setdefault(p[0], []).append((int(p[1]), int(p[3]), int(p[4])))
    return {k: np.asarray(v, dtype=float) for k, v in out.items()}


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


class _NoBus:
    """The bus between two runs (QEMU not started): nothing to receive."""

    def recv(self, timeout: float | None = None) -> None:
        return None

    def shutdown(self) -> None:
        pass


class QemuProcess:
    """qemu-system-arm running the PIL image. Its output, one stream: QEMU's messages and
    the firmware's semihosting console (QEMU 7.2 writes that to stderr); the firmware's
    JSON summary is the last line that is an object."""

    def __init__(self, args: list[str]):
        self.args = args
        # die_with_parent: a QEMU whose bench died would wait on the link for ever.
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True,
                                     preexec_fn=die_with_parent)
        self.out: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.out.append(line.rstrip("\n"))

    def alive(self) -> bool:
        return self.proc.poll() is None

    def kill(self) -> None:
        if self.alive():
            self.proc.kill()
        self.proc.wait()

    def wait(self, timeout_s: float) -> dict[str, Any] | None:
        """Waits for the exit (kills QEMU after timeout_s); the firmware's summary with
        QEMU's exit status, or None if it printed none."""
        try:
            self.proc.wait(timeout=timeout_s)
        except subprocess.TimeoutExpired:
            self.kill()
        self._t.join(timeout=2.0)
        for line in reversed(self.out):
            if line.startswith("{"):
                try:
                    s = json.loads(line)
                except json.JSONDecodeError:
                    break
                s["exit_status"] = self.proc.returncode
                return s
        return None

    def tail(self) -> str:
        return "\n".join(self.out[-20:])


class PilTransport(CanTransport):
    """The CAN HIL bench's motor drivers, over SLCAN to QEMU instead of vcan0 to bc_fw.
    One QEMU per run, started by reset(); its frames come through the same driver
    emulation (CanTransport._on_frame), plus the timing frames."""

    transport_name = "pil"

    def __init__(self, settings: ControllerSettings, opts: PilOptions | None = None):
        self.pil = opts or PilOptions()
        for name in ("solver", "horizon", "mpc_period_ticks"):
            if getattr(settings, name) != getattr(IMAGE_SETTINGS, name):
                raise PilUnavailable(
                    f"the PIL image runs the default controller ({name} = "
                    f"{getattr(IMAGE_SETTINGS, name)!r}); the scenario asks for "
                    f"{getattr(settings, name)!r}")
        if not Path(self.pil.elf).exists():
            raise PilUnavailable(f"{self.pil.elf} is missing: run `make pil-image`")
        # As CanTransport.__init__, with the bus opened per run (_start_fw).
        self._load_messages()
        self._host_init(settings, HilOptions(mode="lockstep", timeout_ms=self.pil.timeout_ms,
                                             start_timeout_s=self.pil.start_timeout_s))
        self.bus: Any = _NoBus()
        self.log = None
        self._init_run()

    def _init_run(self) -> None:
        super()._init_run()
        self.timing: list[tuple[int, int, int, int]] = []
        self.regions: dict[str, np.ndarray] = {}

    def _plugin(self) -> Path | None:
        p = self.pil.plugin
        return Path(p) if p is not None and Path(p).exists() else None

    def qemu_args(self, port: int, regions: Path | None = None) -> list[str]:
        a = [self.pil.qemu, "-M", MACHINE, "-nographic", "-monitor", "none",
             "-serial", f"tcp:127.0.0.1:{port},server=on,wait=on,nodelay=on",
             "-icount", f"shift={self.pil.icount_shift},sleep=off",
             "-semihosting-config", "enable=on,target=native",
             "-kernel", str(self.pil.elf)]
        plugin = self._plugin()
        if plugin is not None and regions is not None:
            a += ["-plugin", f"{plugin},elf={self.pil.elf},out={regions}"]
        return a

    # ------------------------------------------------------------ lifecycle
    def _open_link(self, port: int) -> Any:
        bus = self.can.Bus(interface="slcan", channel=f"socket://127.0.0.1:{port}",
                           sleep_after_open=0)
        # pyserial's socket:// leaves Nagle on: python-can writes each frame on its own, so
        # the second and third replies of a tick would wait for the first one's delayed
        # ACK (40 ms here). QEMU's end has nodelay=on.
        bus.serialPortOrig._socket.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        return bus

    def _start_fw(self, settings: ControllerSettings) -> None:
        port = _free_port()
        self._tmp = tempfile.TemporaryDirectory(prefix="pil-")
        self._regions_file = Path(self._tmp.name) / "regions.txt"
        self.fw = QemuProcess(self.qemu_args(port, self._regions_file))
        deadline = time.perf_counter() + self.pil.start_timeout_s
        while True:        # QEMU listens once it has set up the machine
            try:
                self.bus = self._open_link(port)
                break
            except self.can.CanError as e:
                if not self.fw.alive() or time.perf_counter() > deadline:
                    self.fw.kill()
                    raise RuntimeError(f"QEMU did not accept the link: {e}\n"
                                       + self.fw.tail()) from None
                time.sleep(0.02)

    def _stop_fw(self) -> None:
        """SLCAN close (C) ends the firmware's run: it sends the exit-motor-mode frames,
        prints its summary and exits."""
        if self.fw is None:
            return
        if self.fw.alive():
            try:
                self.bus.close()
                t_end = time.perf_counter() + 2.0
                while self.motor_mode.any() and time.perf_counter() < t_end:
                    f = self.bus.recv(0.05)
                    if f is not None:
                        self._on_frame(f, 0.0)
            except self.can.CanError:
                pass            # QEMU already gone
        s = self.fw.wait(10.0)
        if s is not None:
            self.fw_summary = s
        self.fw = None
        if self._regions_file.exists():
            self.regions = read_regions(self._regions_file)
        self._tmp.cleanup()
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001 - the socket may be closed by QEMU already
            pass
        self.bus = _NoBus()

    # ------------------------------------------------------------ receive
    def _on_frame(self, f: Any, now_ms: float) -> None:
        if f.arbitration_id == ID_TIMING:
            try:
                self.timing.append(decode_timing(bytes(f.data)))
            except ValueError:
                self.rx["bad_dlc"] += 1
            return
        super()._on_frame(f, now_ms)

    # ------------------------------------------------------------ report
    def report(self) -> dict[str, Any]:
        """The run JSON's "pil" object (call after close(): it holds the firmware's
        summary)."""
        link = super().report()
        t = np.asarray(self.timing, dtype=float).reshape(-1, 4)
        us = 1e6 / CLOCK_HZ
        insn_per_count = 1e9 / CLOCK_HZ / 2 ** self.pil.icount_shift
        mpc = t[:, 1][t[:, 1] > 0]
        flags = t[:, 2].astype(int) & 0xF
        age = t[:, 2].astype(int) >> 4
        fw = self.fw_summary or {}
        for k in ("transport", "firmware"):
            link.pop(k, None)
        return {
            "board": MACHINE, "cpu": "Cortex-M4F", "precision": "float32",
            "elf": str(self.pil.elf), "icount_shift": self.pil.icount_shift,
            "ns_per_instruction": 2 ** self.pil.icount_shift,
            "systick_hz": CLOCK_HZ, "instructions_per_count": insn_per_count,
            "ticks": int(t.shape[0]),
            "isr_us": percentiles(t[:, 0] * us),
            "mpc_us": percentiles(mpc * us),
            "mpc_steps_timed": int(mpc.size),
            "deadline_misses": int(np.count_nonzero(flags & FLAG_MISS)),
            "isr_overruns": int(np.count_nonzero(flags & FLAG_OVERRUN)),
            "no_input_ticks": int(np.count_nonzero(flags & FLAG_NO_INPUT)),
            "plan_age_ticks": {str(a): int(np.count_nonzero(age == a))
                               for a in np.unique(age)},
            "tick_numbers_in_order": bool(np.all(np.diff(t[:, 3]) % 65536 == 1)),
            "cycles": self.cycle_report(),
            "firmware": fw or None,
            "link": link,
        }

    def cycle_report(self) -> dict[str, Any] | None:
        """Cycles per interrupt (isr: entry to the commands, the fast step inside) and per
        MPC task step (task), in the plugin's Cortex-M4 model, with instructions beside
        them; the SPEC's budgets at 168 MHz (interrupt <= 25 % of the tick, task <= 5 ms)
        from budgets/wcet_budgets.json ("pil")."""
        if not self.regions:
            return None
        budgets = json.loads(BUDGETS.read_text()).get("pil", {}) if BUDGETS.exists() else {}
        out: dict[str, Any] = {
            "model": "Cortex-M4 TRM classes (tools/qemu_plugin/m4_cycles.h), "
                     f"refill {PLUGIN_REFILL}, no flash wait states",
            "cpu_hz": CPU_HZ, "budgets": budgets}
        for name in ("isr", "task", "tick", "mpc"):
            r = self.regions.get(name)
            if r is None or not len(r):
                continue
            out[name] = {"n": int(len(r)), "insns": percentiles(r[:, 0]),
                         "cycles": percentiles(r[:, 1]),
                         "cycles_refill1": percentiles(r[:, 1] - (PLUGIN_REFILL - 1) * r[:, 2])}
        if "isr" in out:
            out["isr_max_tick_fraction"] = out["isr"]["cycles"]["max"] / (CPU_HZ * 1e-3)
        if "task" in out:
            out["task_max_ms"] = out["task"]["cycles"]["max"] / CPU_HZ * 1e3
        isr, task = self.regions.get("isr"), self.regions.get("task")
        if isr is not None and task is not None and len(isr):
            # What the emulated clock (one instruction per 8 ns) cannot show: MPC steps
            # whose cycles, with one interrupt's, exceed the 1 ms tick at 168 MHz, i.e.
            # steps that would miss their deadline on the real chip.
            # The count moves with the refill: the steps of a warm solve sit near the line.
            tick = CPU_HZ * 1e-3
            for key, refill in (("task_steps_over_tick_at_cpu_hz", PLUGIN_REFILL),
                                ("task_steps_over_tick_at_cpu_hz_refill1", 1)):
                cyc = lambda r: r[:, 1] - (PLUGIN_REFILL - refill) * r[:, 2]  # noqa: E731
                out[key] = int(np.count_nonzero(cyc(task) + cyc(isr).max() > tick))
        return out


def summary(run_dirs: list[Path]) -> dict[str, Any]:
    """One JSON for `make pil`: per run folder (DIR/run.json of `run --transport pil`) its
    verdict and "pil" object; "ok" when every tick of every run was answered in lock-step
    with no deadline miss and no ISR overrun."""
    runs: dict[str, Any] = {}
    ok = True
    for d in run_dirs:
        r = json.loads((Path(d) / "run.json").read_text())
        p = r.get("pil") or {}
        link = p.get("link") or {}
        clean = (p.get("deadline_misses") == 0 and p.get("isr_overruns") == 0
                 and link.get("lockstep_timeouts") == 0 and p.get("ticks") == r.get("ticks"))
        ok &= clean
        runs[Path(d).name] = {k: r.get(k) for k in ("scenario", "run_index", "success",
                                                   "settle_time_s", "ticks", "wall_s")} | {
            "lockstep_clean": clean, "pil": p}
    return {"ok": ok, "runs": runs}


def main(argv: list[str] | None = None) -> int:
    import argparse
    import sys
    ap = argparse.ArgumentParser(prog="python -m sim_bridge.pil",
                                 description="summary DIR...: the runs of `make pil` in one JSON")
    ap.add_argument("command", choices=("summary",))
    ap.add_argument("dirs", nargs="+", type=Path)
    a = ap.parse_args(argv)
    s = summary(a.dirs)
    for name, r in s["runs"].items():
        p = r["pil"]
        cyc = (p.get("cycles") or {})
        print(f"pil {name}: success={r['success']} ticks={r['ticks']} "
              f"misses={p.get('deadline_misses')} isr max {p['isr_us']['max']:.1f} us "
              f"mpc max {p['mpc_us']['max']:.1f} us; cycles isr max "
              f"{(cyc.get('isr') or {}).get('cycles', {}).get('max')} task max "
              f"{(cyc.get('task') or {}).get('cycles', {}).get('max')}", file=sys.stderr)
    print(json.dumps(s, indent=2))
    return 0 if s["ok"] else 1


if __name__ == "__main__":
    raise SystemExit(main())
