"""Options of a HIL run: the transport settings and the faults to inject (dataclasses,
filled by sim_bridge.hil.cli from the command line). Imports nothing of the package."""
from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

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
    logger_stall_ms: float = 0.0           # --lcm-log: stall the logger once this long
    seed: int = 0

    def any(self) -> bool:
        return bool(self.drop or self.duplicate or self.reorder or self.bitflip
                    or self.delay_ms or self.jitter_ms or self.freeze_sensor_at is not None
                    or self.kill_firmware_at is not None or self.logger_stall_ms)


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
    lcm_log: Path | None = None            # record the LCM run (sim_bridge.hil.lcm_logger)
    log_queue: int | None = None           # its subscription queue (messages); None: the
                                           # logger's QUEUE_CAPACITY
    can_log: Path | None = None            # write the CAN frames (candump -l format)


