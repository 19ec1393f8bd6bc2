"""The LCM log writer of `hil --lcm-log FILE`: a child process on the lcm Python API that
records every channel to an LCM event log (the format of lcm-logger, read by
lcm.EventLog, lcm-logplayer and `hil replay`).

Why not lcm-logger: its subscription keeps LCM's default queue of 30 messages and drops the
rest without a word, so a logger stalled for more than about 8 ms of this bench's traffic
(about 4 messages per 1 ms tick) lost records (docs/hil.md). Here the subscription's
queue holds QUEUE_CAPACITY messages.

    python -m sim_bridge.hil.lcm_logger FILE [--lcm-url URL] [--sync-channel CH]
        [--tick-channel CH] [--queue N] [--stall-ms MS --stall-after N]

Protocol with the bench (LcmLogger below):
- ready: after subscribing it logs every message; the bench publishes "start" on the sync
  channel until the logger, having written one, prints "lcm_logger: ready".
- done: on "end" on the sync channel (written as the log's last event), or SIGTERM/SIGINT,
  or the death of its parent (PR_SET_PDEATHSIG), it closes the file and prints its JSON
  summary as its last stdout line: events by channel, the queue capacity, the longest
  gap between two handled bench-tick records (ms: the stalls it rode out) and whether
  "end" was seen.
- --stall-ms MS: fault injection for tests, one stall of MS inside the handler after
  --stall-after events (the receive thread of liblcm keeps queueing meanwhile).

Event times are the logger's wall clock when it handles a message (the Python API gives
no receive time), so after a stall they bunch up; replay does not use them.
"""
from __future__ import annotations

import argparse
import json
import os
import select
import signal
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from .proc import die_with_parent

# Messages the subscription may queue while the logger is stalled. LCM 1.5's udpm provider
# holds at most 2000 received messages (LCM_DEFAULT_RECV_BUFS), so a deeper queue holds no
# more: about 500 ms of this bench's traffic (about 4 messages per 1 ms tick). Measured
# (real-time run, injected stall): 150, 300 and 500 ms kept every record, 800 ms lost
# 134 of 2000; the longest machine stall measured on the build VM was 168 ms.
QUEUE_CAPACITY = 2000
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"


class LcmLogger:
    """The logger as a child process of the bench, writing `path` (see the docstring)."""

    def __init__(self, path: Path, url: str, lc: Any, sync_channel: str, tick_channel: str,
                 queue: int = QUEUE_CAPACITY, stall_ms: float = 0.0, stall_after: int = 1000,
                 timeout_s: float = 10.0):
        self.path, self.lc, self.sync = Path(path), lc, sync_channel
        self.summary: dict[str, Any] | None = None
        if self.path.exists():
            self.path.unlink()
        # A 4 MiB socket buffer (capped by the kernel's rmem_max) for the kernel's side.
        if "recv_buf_size" not in url:
            url += ("&" if "?" in url else "?") + "recv_buf_size=4194304"
        # Started from a SCHED_FIFO bench it would inherit the bench's priority, and the
        # bench's catch-up burst after a stall (it does not block) would starve it: one
        # level above the bench, with the firmware.
        rt = [] if os.sched_getscheduler(0) != os.SCHED_FIFO else [
            "chrt", "-f", str(min(os.sched_getparam(0).sched_priority + 1, 99))]
        args = [*rt, sys.executable, "-m", "sim_bridge.hil.lcm_logger", str(self.path),
                "--lcm-url", url, "--sync-channel", sync_channel, "--tick-channel",
                tick_channel, "--queue", str(queue)]
        if stall_ms > 0:
            args += ["--stall-ms", str(stall_ms), "--stall-after", str(stall_after)]
        # the package as this process found it, whatever the child's sys.path
        root = str(Path(__file__).resolve().parents[2])
        env = dict(os.environ, PYTHONPATH=os.pathsep.join(
            filter(None, [root, os.environ.get("PYTHONPATH")])))
        self.proc = subprocess.Popen(args, stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, env=env,
                                     preexec_fn=die_with_parent)
        deadline = time.perf_counter() + timeout_s
        while True:
            if self.proc.poll() is not None or time.perf_counter() > deadline:
                self.stop()
                raise RuntimeError(f"the LCM logger did not start logging {self.path}: "
                                   f"{self.proc.stderr.read() if self.proc.stderr else ''}")
            self.lc.publish(self.sync, b"start")
            if select.select([self.proc.stdout], [], [], 0.02)[0]:
                line = self.proc.stdout.readline()
                if line.startswith("lcm_logger: ready"):
                    break

    def stop(self, timeout_s: float = 10.0) -> dict[str, Any] | None:
        """Send "end", wait for the logger to write it and exit; its summary."""
        if self.proc.poll() is None:
            self.lc.publish(self.sync, b"end")
            try:
                self.proc.wait(timeout=timeout_s)
            except subprocess.TimeoutExpired:       # "end" lost: close it anyway
                self.proc.terminate()
                try:
                    self.proc.wait(timeout=timeout_s)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait()
        out, _ = self.proc.communicate()
        for line in reversed((out or "").splitlines()):
            if line.startswith("{"):
                self.summary = json.loads(line)
                break
        return self.summary


def main(argv: list[str] | None = None) -> int:
    import lcm
    ap = argparse.ArgumentParser(prog="lcm_logger", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("file", type=Path)
    ap.add_argument("--lcm-url", default=LCM_URL)
    ap.add_argument("--sync-channel", default="TPM_LOG_SYNC")
    ap.add_argument("--tick-channel", default="TPM_BENCH")
    ap.add_argument("--queue", type=int, default=QUEUE_CAPACITY, metavar="N")
    ap.add_argument("--stall-ms", type=float, default=0.0, metavar="MS")
    ap.add_argument("--stall-after", type=int, default=1000, metavar="N")
    a = ap.parse_args(argv)
    stop = []
    for s in (signal.SIGTERM, signal.SIGINT):
        signal.signal(s, lambda *_: stop.append(1))
    lc = lcm.LCM(a.lcm_url)
    log = lcm.EventLog(str(a.file), "w", overwrite=True)
    st: dict[str, Any] = {"events": 0, "channels": {}, "queue_capacity": a.queue,
                          "max_tick_gap_ms": 0.0, "stall_injected_ms": a.stall_ms,
                          "started": False, "end_seen": False}
    last = [None]

    def on_event(channel: str, data: bytes) -> None:
        log.write_event(int(time.time() * 1e6), channel, data)
        st["events"] += 1
        st["channels"][channel] = st["channels"].get(channel, 0) + 1
        if channel == a.sync_channel:
            if data == b"start" and not st["started"]:
                st["started"] = True
                print("lcm_logger: ready", flush=True)
            elif data == b"end":
                st["end_seen"] = True
        elif channel == a.tick_channel:
            # one per bench tick: a longer gap between two is a stall of this process
            now = time.perf_counter()
            if last[0] is not None:
                st["max_tick_gap_ms"] = max(st["max_tick_gap_ms"], (now - last[0]) * 1e3)
            last[0] = now
        if a.stall_ms > 0 and st["events"] == a.stall_after:
            time.sleep(a.stall_ms * 1e-3)        # injected: dispatch stalls, receive goes on

    sub = lc.subscribe(".*", on_event)
    sub.set_queue_capacity(a.queue)
    while not stop and not st["end_seen"]:
        lc.handle_timeout(50)
    lc.unsubscribe(sub)
    log.close()
    print(json.dumps(st), flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
