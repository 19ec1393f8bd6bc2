"""What the bench does to the messages it sends (drop, duplicate, reorder, bit flips,
delay) and what an emulated motor driver applies when commands stop. Shared by the
transports; imports only sim_bridge.hil.options of the package."""
from __future__ import annotations

from typing import Any

import numpy as np

from .options import Faults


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

    def report(self) -> dict[str, Any]:
        """What was injected (counts) and asked for (the Faults settings but the seed)."""
        return dict(self.n, **{k: v for k, v in vars(self.f).items() if k != "seed"})

    def _release(self, now_s: float) -> list[Any]:
        if not self.delayed:
            return []
        due = sorted(x for x in self.delayed if x[0] <= now_s)
        self.delayed = [x for x in self.delayed if x[0] > now_s]
        return [x[2] for x in due]


