"""Time on the bench side of a real-time run: absolute 1 ms deadlines, SCHED_FIFO, no
garbage-collector pauses, the real-time premise, and latency percentiles. Shared by the
transports; imports nothing of the package."""
from __future__ import annotations

import contextlib
import gc
import os
import time
from collections.abc import Iterator
from typing import Any

import numpy as np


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


def realtime_report(clock: WallClock, fw: dict[str, Any] | None) -> dict[str, Any]:
    """The bench side of a real-time run for the transports' reports: deadline misses, tick
    lateness (us, the first tick excluded: it sets the clock) and the premise."""
    late = np.asarray(clock.late_us[1:], float)
    return {"bench_deadline_misses": clock.misses,
            "bench_tick_lateness_us": percentiles(late),
            "bench_jitter_us_std": float(late.std()) if late.size else None,
            "realtime_premise": realtime_premise(late, fw)}
