"""Replay of an LCM log into the bench (SPEC 7: logs written by lcm-logger replay into the
bench): rebuilds run.npz, run.json and the plots of a logged HIL run.

    python -m sim_bridge hil replay LOG [--scenario SCN.toml [--run-index I] [--seed N]]
        [--out DIR] [--no-plots] [--channel-prefix TPM_]

The recorded torques drive the MuJoCo plant again from the run's start state; MuJoCo is
deterministic, so the plant columns (q, com, ground force, foot checks, ...) come out as in
the live run, and the recorded measurements check it ("replay" -> "max_abs_q_meas_diff",
0 for the ideal encoder). Sources, best first:

- <prefix>BENCH records (the bench writes them while logging,
  sim_bridge.hil.lcm_types.BenchRecord): per tick the measurement the bench was given, the
  torque it applied (after the motor-hold rule) and the controller fields it recorded. Exact in lock-step and in real-time runs,
  with or without injected faults.
- otherwise the standard channels, read as a lock-step run: the state with seq k, the
  command with seq k (a missing one: the last torque for 20 ticks, then zero, as the
  emulated drivers do), the status with seq k for the ALIP state and plan, the reference
  in force when state k was logged.

The plant (mass and length scales, encoder, actuation delay, pushes) and the start state
come from --scenario and --run-index when given (needed for a non-nominal plant or an
encoder that is not ideal); without them the nominal plant starts at the first recorded
measurement. The metrics are the scenario's kind, else "hvt" when h_ref changes in the
log, else "rist". The JSON also gives round trips seen by the logger (state -> command with
the same seq, logger receive times).
"""
from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .clock import percentiles
from .lcm_types import BenchRecord, import_tpm

@dataclass
class LogContents:
    records: list[BenchRecord]
    states: dict[int, tuple[int, Any]]      # seq -> (log utime, joint_state_t)
    cmds: dict[int, tuple[int, Any]]        # seq -> (log utime, joint_command_t)
    status: dict[int, Any]                  # seq -> controller_status_t
    ref_at_state: dict[int, Any]            # seq -> reference_t in force when logged
    sync: list[bytes]
    n_events: int


def read_log(path: Path, prefix: str = "TPM_") -> LogContents:
    """Every event of an LCM log (lcm-logger or the file:// provider), by channel."""
    import lcm
    tpm = import_tpm()
    log = lcm.EventLog(str(path), "r")
    c = LogContents([], {}, {}, {}, {}, [], 0)
    ref = None
    ch = {prefix + k: k for k in ("STATE", "CMD", "REF", "STATUS", "BENCH", "LOG_SYNC")}
    while True:
        try:
            ev = log.read_next_event()
        except OSError:       # end of the log (lcm 1.5 raises here)
            break
        if ev is None:
            break
        c.n_events += 1
        kind = ch.get(ev.channel)
        try:
            if kind == "BENCH":
                c.records.append(BenchRecord.decode(ev.data))
            elif kind == "STATE":
                m = tpm.joint_state_t.decode(ev.data)
                c.states.setdefault(m.seq, (ev.timestamp, m))
                c.ref_at_state.setdefault(m.seq, ref)
            elif kind == "CMD":
                m = tpm.joint_command_t.decode(ev.data)
                c.cmds.setdefault(m.seq, (ev.timestamp, m))
            elif kind == "STATUS":
                m = tpm.controller_status_t.decode(ev.data)
                c.status.setdefault(m.seq, m)
            elif kind == "REF":
                ref = tpm.reference_t.decode(ev.data)
            elif kind == "LOG_SYNC":
                c.sync.append(bytes(ev.data))
        except ValueError:    # a corrupted message (bit-flip injection): not replayed
            continue
    log.close()
    return c


def _records_from_channels(c: LogContents, hold_ticks: int = 20) -> list[BenchRecord]:
    """Lock-step reading of the standard channels (no bench records in the log)."""
    out: list[BenchRecord] = []
    last_tau, last_k = np.zeros(3), None
    for seq in sorted(c.states):
        _, s = c.states[seq]
        cmd = c.cmds.get(seq)
        fresh = cmd is not None
        if fresh:
            m = cmd[1]
            last_tau, last_k = np.array(m.tau, float), seq
            tau = last_tau.copy()
        elif last_k is not None and seq - last_k <= hold_ticks:
            tau = last_tau.copy()
        else:
            tau = np.zeros(3)
        r = c.ref_at_state.get(seq)
        st = c.status.get(seq)
        m = cmd[1] if fresh else None
        out.append(BenchRecord(
            seq=seq, t_s=s.utime * 1e-6, q=np.array(s.q, float), qd=np.array(s.qd, float),
            tau=tau, h_ref=0.9 if r is None else r.h_ref,
            torso_ref=np.pi / 2 if r is None else r.torso_ref,
            enable=r is not None and r.mode_request == 1, fresh=fresh,
            mode=0 if m is None else m.mode, faults=0 if m is None else m.faults & 0xFFFFFFFF,
            mpc_code=0 if m is None else m.mpc_code, mpc_iters=0 if m is None else m.mpc_iters,
            mpc_grad_norm=0.0 if m is None else m.mpc_grad_norm, mpc_solved=False,
            solve_us=0.0 if st is None else st.tick_us,
            alip=np.zeros(2) if st is None else np.array(st.alip, float),
            plan=np.zeros(2) if st is None else np.array(st.plan, float)))
    return out


def replay(log_path: Path, scenario: Path | None = None, run_index: int = 0,
           seed: int | None = None, out_dir: Path | None = None, plots: bool = True,
           prefix: str = "TPM_", use_bench: bool = True) -> dict[str, Any]:
    """The run JSON of a logged run (see the module docstring); writes DIR/run.npz etc."""
    import dataclasses

    from .. import metrics
    from ..plant import Plant, PlantConfig, Recorder
    from ..runner import gravity_torque, json_dumps, load_scenario

    c = read_log(Path(log_path), prefix)
    if not use_bench:
        c.records = []
    source = "bench" if c.records else "state/cmd"
    recs = sorted(c.records, key=lambda r: r.seq) if c.records else _records_from_channels(c)
    if not recs:
        raise ValueError(f"{log_path}: no {prefix}BENCH or {prefix}STATE messages")
    if scenario is not None:
        scn = load_scenario(scenario)
        if seed is not None:
            scn = dataclasses.replace(scn, seed=int(seed))
        spec = scn.draw(run_index)
        kind, name, pcfg, pushes = scn.kind, scn.name or scn.kind, spec.plant, spec.pushes
        scn_seed = int(scn.seed)
        q0, qd0 = np.asarray(spec.q0, float), np.asarray(spec.qd0, float)
    else:
        h = np.array([r.h_ref for r in recs])
        kind = "hvt" if np.any(h != h[0]) else "rist"
        name, pcfg, pushes, scn_seed = f"replay ({kind})", PlantConfig(), (), -1
        q0, qd0 = recs[0].q.copy(), recs[0].qd.copy()
    plant = Plant(pcfg)
    meas = plant.reset(q0, qd0, pushes=pushes)
    if plant.delay_steps:
        meas = plant.reset(q0, qd0, tau_fill=gravity_torque(plant), pushes=pushes)
    rec = Recorder()
    dq = 0.0
    gaps = 0
    prev = None
    for r in recs:
        if prev is not None and r.seq != prev + 1:
            gaps += 1
        prev = r.seq
        dq = max(dq, float(np.max(np.abs(meas.q - r.q))), float(np.max(np.abs(meas.qd - r.qd))))
        out = r.output()
        report, nxt = plant.step(out.tau)
        rec.append(meas, out, report, r.h_ref, r.torso_ref)
        meas = nxt
    arrays = rec.arrays(plant)
    arrays["scenario_seed"] = np.array(scn_seed)      # -1: no scenario given
    arrays["run_index"] = np.array(int(run_index))
    result = metrics.summarize(arrays, kind)
    rtt = [(c.cmds[s][0] - c.states[s][0]) for s in c.states if s in c.cmds]
    result.update(scenario=name, run_index=int(run_index), ticks=len(recs),
                  duration_s=len(recs) * plant.dt, q0=[float(x) for x in q0],
                  qd0=[float(x) for x in qd0])
    result["replay"] = {
        "log": str(log_path), "source": source, "events": c.n_events, "records": len(recs),
        "seq_gaps": gaps, "complete": bool(c.sync and c.sync[-1] == b"end"),
        "max_abs_q_meas_diff": dq,
        "states": len(c.states), "commands": len(c.cmds), "status": len(c.status),
        "logger_round_trip_us": percentiles(rtt),
    }
    if out_dir is not None:
        out_dir = Path(out_dir)
        out_dir.mkdir(parents=True, exist_ok=True)
        np.savez_compressed(out_dir / "run.npz", **arrays)
        files: dict[str, Any] = {"npz": "run.npz", "json": "run.json"}
        if plots:
            from ..plots import plot_run
            files["plots"] = [p.name for p in plot_run(out_dir / "run.npz", out_dir)]
        result["files"] = files
        (out_dir / "run.json").write_text(json_dumps(result, indent=2) + "\n")
    return result


def main(argv: list[str]) -> int:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge hil replay", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("log", type=Path)
    ap.add_argument("--scenario", type=Path, default=None)
    ap.add_argument("--run-index", type=int, default=0)
    ap.add_argument("--seed", type=int, default=None)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--no-plots", action="store_true")
    ap.add_argument("--channel-prefix", default="TPM_")
    ap.add_argument("--ignore-bench", action="store_true",
                    help="read only the standard channels (as a lock-step run)")
    a = ap.parse_args(argv)
    from ..runner import json_dumps
    from ..scenario import ScenarioError
    try:
        r = replay(a.log, a.scenario, a.run_index, a.seed, a.out, plots=not a.no_plots,
                   prefix=a.channel_prefix, use_bench=not a.ignore_bench)
    except (OSError, ValueError, ScenarioError) as e:
        print(f"sim_bridge hil replay: error: {e}", file=sys.stderr)
        return 2
    print(json_dumps(r))
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
