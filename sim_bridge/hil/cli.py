"""HIL bench (SPEC 8): the MuJoCo host plays the robot for the firmware host process.

    python -m sim_bridge hil SCENARIO.toml --transport lcm|can [--mode lockstep|realtime]
        [--firmware PATH | --attach] [--out DIR] [--duration S] [--run-index I]
        [--timeout-ms MS] [--motor-timeout-ms MS] [--rt-priority N]
        [--lcm-log FILE | --can-log FILE] [fault options]
    python -m sim_bridge hil replay LOG [--scenario SCN] [--out DIR]   (sim_bridge.hil.replay)

- LCM: publishes tpm.joint_state_t (seq, utime) and tpm.reference_t, receives
  tpm.joint_command_t and tpm.controller_status_t (sim_bridge.hil.lcm_transport).
- CAN: emulates the three MIT motor drivers on SocketCAN (sim_bridge.hil.can_transport):
  replies (quantised with the DBC ranges through cantools) to every command, zero torque
  when commands stop for longer than the driver timeout.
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
- Logs: --lcm-log FILE records the run (sim_bridge.hil.lcm_logger: all channels, plus the
  bench's own per-tick record on <prefix>BENCH); --can-log FILE (default DIR/candump.log with --out)
  writes the CAN frames in candump -l format and the JSON gets "can_bus_load".
  `hil replay LOG` rebuilds run.npz, run.json and the plots from an LCM log.

The run goes through `sim_bridge.runner.run_scenario`, so the JSON, run.npz and plots are
those of `python -m sim_bridge run`, plus a "hil" section. The last stdout line is the JSON.

Fault injection (applied to what the bench sends; seeded by --fault-seed):
    --drop RATE  --duplicate RATE  --reorder RATE  --bitflip RATE   per message / frame
    --delay-ms MS  --jitter-ms MS     extra send delay (real-time mode; + U(0, jitter))
    --freeze-sensor-at S              joint readings stuck from t = S on (stuck sensor)
    --kill-firmware-at S              SIGKILL the firmware process at t = S
    --logger-stall-ms MS              with --lcm-log: the logger stalls once for MS
"""
from __future__ import annotations

import argparse
import sys
from pathlib import Path

from ..runner import json_dumps, load_scenario, run_scenario
from ..scenario import ScenarioError
from .clock import RtScheduling, no_gc_pauses
from .options import LCM_URL, Faults, HilOptions
from .transports import make_transport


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
                    help="LCM: record the run (sim_bridge.hil.lcm_logger; replay: hil "
                         "replay FILE)")
    ap.add_argument("--log-queue", type=int, default=None, metavar="N",
                    help="the logger's subscription queue in messages (default "
                         "sim_bridge.hil.lcm_logger.QUEUE_CAPACITY; lcm-logger's was 30)")
    ap.add_argument("--logger-stall-ms", type=float, default=0.0, metavar="MS",
                    help="fault injection: the logger stalls once for MS, 1000 events in")
    ap.add_argument("--can-log", type=Path, default=None, metavar="FILE",
                    help="CAN: candump -l format frame log (default DIR/candump.log)")
    return ap


def main(argv: list[str]) -> int:
    if argv and argv[0] == "replay":
        from .replay import main as replay_main
        return replay_main(argv[1:])
    a = _parser().parse_args(argv)
    if not 0 <= a.rt_priority <= 98:
        print("sim_bridge hil: --rt-priority must be in 0..98", file=sys.stderr)
        return 2
    if (a.log_queue is not None and a.log_queue < 1) or a.logger_stall_ms < 0:
        print("sim_bridge hil: --log-queue must be >= 1 and --logger-stall-ms >= 0",
              file=sys.stderr)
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
                    kill_firmware_at=a.kill_firmware_at,
                    logger_stall_ms=a.logger_stall_ms, seed=a.fault_seed)
    opts = HilOptions(mode=a.mode, firmware=a.firmware, attach=a.attach, lcm_url=a.lcm_url,
                      can_if=a.can_if, timeout_ms=a.timeout_ms,
                      motor_timeout_ms=a.motor_timeout_ms, faults=faults,
                      rt_priority=a.rt_priority, lcm_log=a.lcm_log, can_log=a.can_log,
                      log_queue=a.log_queue)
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
