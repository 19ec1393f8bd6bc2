"""HIL transport over SocketCAN (SPEC 7, 8): the bench emulates the three MIT motor
drivers (IDs 1..3) for bc_fw, the bus master.

Each emulated driver enters motor mode on FF..FC, leaves it on FF..FD (zero torque), and
answers every frame on its command ID with a reply (id | p 16 | v 12 | t 12), quantised
with the ranges of can/tpm.dbc through cantools. Commands are decoded the same way; the
applied torque is t_ff (the firmware sends kp = kd = 0). Like a real driver, a motor holds
the last torque for at most --motor-timeout-ms without a command, then applies zero.

Lock-step: step k sends the three replies carrying the state at t_k (the answer to the
previous commands; for k = 0 the answer to the enter frames) and waits for the three
commands. Real-time: on each 1 ms wall-clock tick the bench answers every frame that
arrived since the last tick with the current state, and applies the newest commands.
The reference goes in the REF frame (0x020) whenever it changes, before the replies.
Status frames (0x021) give mode, faults and the MPC code; the ALIP state and plan are
not on the CAN bus (zeros in run.npz).

Frame log (--can-log FILE, default DIR/candump.log): every frame on the bus as the bench
sees it (its own at send time, the firmware's with the kernel's receive time stamp), one
`(seconds) vcan0 IDX#DATA T|R` line each (python-can's CanutilsLogWriter: candump -l
format with the direction), read by canplayer, log2asc and `cantools decode can/tpm.dbc`. The JSON's "can_bus_load" comes from that file
(`can_bus_load`): bits per control tick at 1 kHz over 1 Mbit/s, for classic base frames
with and without worst-case bit stuffing.
"""
from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from ..transport import ControllerSettings, StepInput, StepOutput
from .clock import WallClock, percentiles, realtime_report
from .faults import FaultInjector
from .firmware import REPO, FirmwareHost
from .options import HilOptions

DBC = REPO / "can" / "tpm.dbc"
SPECIAL = {0xFC: "enter", 0xFD: "exit", 0xFE: "zero"}
ID_REF, ID_STATUS = 0x020, 0x021


CAN_BITRATE = 1_000_000
def can_frame_bits(dlc: int) -> tuple[int, int]:
    """Bits on the wire of a classic base-format (11-bit ID) data frame with `dlc` bytes,
    including the 3-bit interframe space: (no stuff bits, worst-case stuff bits).
    47 + 8n fixed bits (SOF, ID, RTR, IDE, r0, DLC, CRC 15, delimiters, ACK, EOF 7, IFS 3);
    stuffing covers the 34 + 8n bits from SOF to the CRC, at most one stuff bit per 4 after
    the first (Davis et al. 2007): floor((34 + 8n - 1) / 4)."""
    base = 47 + 8 * dlc
    return base, base + (34 + 8 * dlc - 1) // 4


def can_bus_load(path: str | Path, ticks: int, tick_s: float = 1e-3,
                 bitrate: float = CAN_BITRATE) -> dict[str, Any]:
    """Bus load from a candump log of a run of `ticks` control ticks (see can_frame_bits).

    "per_tick": frames and bits per tick, and the load at the 1 kHz rate (bits per tick /
    tick_s / bitrate): meaningful in lock-step too, where the wall clock is slower.
    "wall_clock": bits over the log's time span / bitrate (real-time runs only: lock-step
    and a TCG VM stretch time)."""
    import can
    with can.CanutilsLogReader(path) as reader:
        frames = list(reader)
    by_id: dict[str, int] = {}
    nom = worst = 0
    for f in frames:
        b, w = can_frame_bits(f.dlc)
        nom += b
        worst += w
        by_id[f"0x{f.arbitration_id:03X}"] = by_id.get(f"0x{f.arbitration_id:03X}", 0) + 1
    n = max(int(ticks), 1)
    span = frames[-1].timestamp - frames[0].timestamp if len(frames) > 1 else 0.0
    return {
        "log": str(path), "frames": len(frames), "frames_by_id": dict(sorted(by_id.items())),
        "bitrate": bitrate, "ticks": int(ticks),
        "frame_bits_8_bytes": list(can_frame_bits(8)),
        "per_tick": {"frames": len(frames) / n, "bits": nom / n, "bits_worst_stuffing": worst / n,
                     "load": nom / n / tick_s / bitrate,
                     "load_worst_stuffing": worst / n / tick_s / bitrate},
        "wall_clock": {"span_s": span,
                       "load": nom / span / bitrate if span > 0 else None,
                       "load_worst_stuffing": worst / span / bitrate if span > 0 else None},
    }


def special_kind(data: bytes) -> str | None:
    if len(data) == 8 and data[:7] == b"\xff" * 7:
        return SPECIAL.get(data[7])
    return None


class CanTransport(FirmwareHost):
    transport_name = "can"

    def _load_messages(self) -> None:
        """python-can and the DBC's frames (commands, replies, reference, status)."""
        import can
        import cantools
        self.can = can
        self.db = cantools.database.load_file(str(DBC))
        self.m_cmd = {m: self.db.get_message_by_frame_id(m) for m in (1, 2, 3)}
        self.m_reply = {m: self.db.get_message_by_frame_id(0x10 + m) for m in (1, 2, 3)}
        self.m_ref = self.db.get_message_by_frame_id(ID_REF)
        self.m_status = self.db.get_message_by_frame_id(ID_STATUS)

    def __init__(self, settings: ControllerSettings, opts: HilOptions):
        import can
        self._load_messages()
        self._host_init(settings, opts)
        self.bus = can.Bus(interface="socketcan", channel=opts.can_if)
        # candump -l format through python-can (its " R"/" T" direction suffix is read by
        # canplayer, log2asc and cantools)
        self.log = (can.CanutilsLogWriter(opts.can_log, channel=opts.can_if)
                    if opts.can_log is not None else None)
        self._init_run()

    # ------------------------------------------------------------ lifecycle
    def _init_run(self) -> None:
        self.motor_mode = np.zeros(3, bool)
        self.tau = np.zeros(3)                 # last commanded torque per motor
        self.last_cmd_ms = np.full(3, -np.inf)
        self.new_cmd = np.zeros(3, bool)
        self.status: dict[str, Any] | None = None
        self.ref_seq = 0
        self.last_ref: tuple | None = None
        self.inj = FaultInjector(self.opts.faults)
        self.clock = WallClock()
        self.frozen: tuple[np.ndarray, np.ndarray] | None = None
        self.killed_at: float | None = None
        self.timeouts = self.holds = self.zero_ticks = self.steps = 0
        self.late = 0                            # lock-step: command frames after a timeout
        self.rx = dict(cmd=0, enter=0, exit=0, zero=0, status=0, bad_dlc=0, bad_cmd=0,
                       other=0)
        self.reply_sent_at = np.full(3, np.nan)
        self.rtt_us: list[float] = []
        self.pending_reply = np.zeros(3, bool)   # real-time: frames to answer
        self.q = np.zeros(3)
        self.qd = np.zeros(3)

    def reset(self, settings: ControllerSettings) -> None:
        if self._keep_run(settings):
            return
        self._stop_fw()
        self._init_run()
        while self.bus.recv(0) is not None:     # stale frames of an earlier run
            pass
        self._start_fw(settings)
        # The master puts the three drivers in motor mode first.
        deadline = time.perf_counter() + self.opts.start_timeout_s
        while not self.motor_mode.all():
            left = deadline - time.perf_counter()
            if left <= 0 or (self.fw is not None and not self.fw.alive()):
                raise RuntimeError("the firmware did not put the motors in motor mode")
            f = self.bus.recv(min(left, 0.1))
            if f is not None:
                self._on_frame(f, 0.0)
        self.pending_reply[:] = True
        self._stepped = False

    def _after_fw_stop(self) -> None:
        # collect the exit frames it sent on the way out
        t_end = time.perf_counter() + 0.2
        while time.perf_counter() < t_end:
            f = self.bus.recv(0.02)
            if f is None:
                break
            self._on_frame(f, 0.0)

    def close(self) -> None:
        self._stop_fw()
        if self.log is not None:
            self.log.stop()
        try:
            self.bus.shutdown()
        except Exception:  # noqa: BLE001
            pass

    def __enter__(self):
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ------------------------------------------------------------ receive (driver side)
    def _on_frame(self, f: Any, now_ms: float) -> None:
        fid, data = f.arbitration_id, bytes(f.data)
        if self.log is not None:
            self.log.on_message_received(f)           # kernel receive time, " R"
        if fid == ID_STATUS:
            if len(data) != 8:
                self.rx["bad_dlc"] += 1
                return
            self.status = self.m_status.decode(data)
            self.rx["status"] += 1
            return
        if fid not in (1, 2, 3):
            self.rx["other"] += 1
            return
        m = fid - 1
        self.pending_reply[m] = True               # a driver answers every frame
        kind = special_kind(data)
        if kind is not None:
            self.rx[kind] += 1
            if kind == "enter":
                self.motor_mode[m] = True
            elif kind == "exit":
                self.motor_mode[m] = False
                self.tau[m] = 0.0
            return
        if len(data) != 8:
            self.rx["bad_dlc"] += 1
            return
        if (data[0] << 8 | data[1]) == 0xFFFF:       # reserved p_des count
            self.rx["bad_cmd"] += 1
            return
        c = self.m_cmd[fid].decode(data, decode_choices=False)
        self.rx["cmd"] += 1
        if fid == 1:
            # The master commands motors 1, 2, 3 in order: motor 1 opens a new set, so the
            # tail of a late set can never be mixed into the next one.
            self.new_cmd[:] = False
        if not np.isnan(self.reply_sent_at[m]):
            self.rtt_us.append((time.perf_counter() - self.reply_sent_at[m]) * 1e6)
            self.reply_sent_at[m] = np.nan
        # kp = kd = 0 from this master; the general MIT law, for any other master:
        tau = (float(c["t_ff"]) + float(c["kp"]) * (float(c["p_des"]) - self.q[m])
               + float(c["kd"]) * (float(c["v_des"]) - self.qd[m]))
        self.tau[m] = tau
        self.last_cmd_ms[m] = now_ms
        self.new_cmd[m] = True

    # ------------------------------------------------------------ send
    def _send(self, fid: int, data: bytes, now_s: float) -> None:
        for d in self.inj.process(data, now_s, flip=self.inj.flip):
            fr = self.can.Message(arbitration_id=fid, data=d, is_extended_id=False)
            self.bus.send(fr)
            self._log_sent(fr)

    def _log_sent(self, fr: Any) -> None:
        """A frame the bench sent, at send time (" T")."""
        if self.log is not None:
            fr.timestamp, fr.is_rx, fr.channel = time.time(), False, self.opts.can_if
            self.log.on_message_received(fr)

    def _send_ref(self, inp: StepInput) -> None:
        ref = (inp.h_ref, inp.torso_ref, bool(inp.enable))
        if ref == self.last_ref:
            return
        self.ref_seq = (self.ref_seq + 1) & 0xFFFF
        data = self.m_ref.encode({"h_ref": float(inp.h_ref), "torso_ref": float(inp.torso_ref),
                                  "mode_request": 1 if inp.enable else 0, "seq": self.ref_seq})
        fr = self.can.Message(arbitration_id=ID_REF, data=data, is_extended_id=False)
        self.bus.send(fr)
        self._log_sent(fr)
        self.last_ref = ref

    def _reply(self, m: int) -> None:
        msg = self.m_reply[m + 1]
        sig = {s.name: s for s in msg.signals}

        def clamp(name: str, x: float) -> float:
            s = sig[name]
            return float(min(max(x, s.minimum), s.maximum))
        applied = self.tau[m] if self.motor_mode[m] else 0.0
        data = msg.encode({"motor_id": m + 1, "p": clamp("p", self.q[m]),
                           "v": clamp("v", self.qd[m]), "t": clamp("t", applied)})
        self.reply_sent_at[m] = time.perf_counter()
        self._send(0x11 + m, data, time.perf_counter())

    def _applied(self, now_ms: float) -> np.ndarray:
        """Torque per driver: fresh command, held command within the timeout, else 0."""
        out = np.zeros(3)
        for m in range(3):
            if not self.motor_mode[m]:
                continue
            if self.new_cmd[m]:
                out[m] = self.tau[m]
            elif now_ms - self.last_cmd_ms[m] <= self.opts.motor_timeout_ms:
                out[m] = self.tau[m]
                self.holds += 1
            else:
                self.zero_ticks += 1
        self.new_cmd[:] = False
        return out

    # ------------------------------------------------------------ step
    def step(self, inp: StepInput) -> StepOutput:
        self._begin_step(inp.t_s)
        q, qd = self._sensed(inp.q, inp.qd, inp.t_s)
        self.q, self.qd = q.copy(), qd.copy()
        now_ms = inp.t_s * 1e3
        if self.opts.mode == "realtime":
            self.clock.wait()
            now_ms = (time.perf_counter() - (self.clock.t0 or 0.0)) * 1e3
            while (f := self.bus.recv(0)) is not None:
                self._on_frame(f, now_ms)
            self._send_ref(inp)
            for m in range(3):
                if self.pending_reply[m]:
                    self._reply(m)
                    self.pending_reply[m] = False
            fresh = bool(self.new_cmd.all())
        else:
            # Commands that came after the last wait timed out belong to an older step.
            while (f := self.bus.recv(0)) is not None:
                self._on_frame(f, now_ms)
            self.late += int(self.new_cmd.sum())
            self.new_cmd[:] = False
            self._send_ref(inp)
            for m in range(3):
                self._reply(m)
            deadline = time.perf_counter() + self.opts.timeout_ms * 1e-3
            while not self.new_cmd.all():
                if self.fw is not None and not self.fw.alive():
                    break
                left = deadline - time.perf_counter()
                if left <= 0:
                    break
                f = self.bus.recv(left)
                if f is not None:
                    self._on_frame(f, now_ms)
            fresh = bool(self.new_cmd.all())
            if not fresh:
                self.timeouts += 1
        tau = self._applied(now_ms)
        out = StepOutput(tau=tau)
        s = self.status
        if s is not None:
            out.mode, out.faults = int(s["mode"]), int(s["faults"])
            out.mpc_code, out.mpc_iters = int(s["mpc_code"]), int(s["mpc_iters"])
        out.mpc_solved = fresh and out.mode == 2
        return out

    # ------------------------------------------------------------ report
    def report(self) -> dict[str, Any]:
        rep: dict[str, Any] = {
            "transport": "can", "mode": self.opts.mode, "can_if": self.opts.can_if,
            "steps": self.steps, "lockstep_timeouts": self.timeouts,
            "timeout_ms": self.opts.timeout_ms, "late_command_frames": self.late,
            "stale_command_holds": self.holds, "zero_torque_ticks": self.zero_ticks,
            "motor_timeout_ms": self.opts.motor_timeout_ms,
            "reply_to_command_us": percentiles(self.rtt_us),
            "driver_rx": dict(self.rx),
            "motor_mode_at_end": [bool(x) for x in self.motor_mode],
            "faults_injected": self.inj.report(),
            "killed_at_s": self.killed_at,
            "firmware": self.fw_summary,
        }
        if self.opts.mode == "realtime":
            rep.update(realtime_report(self.clock, self.fw_summary))
        if self.log is not None:
            self.log.stop()
            rep["can_bus_load"] = can_bus_load(self.opts.can_log, self.steps)
        return rep
