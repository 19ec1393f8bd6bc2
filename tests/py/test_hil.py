"""HIL bench tests (SPEC 8): build/host/bc_fw against the MuJoCo host, over LCM (inside
tools/netns_run.sh) and SocketCAN (inside tools/vm/vm_run.sh, one VM boot for all CAN
checks).  pytest runs on the host and starts the runners as subprocesses.

Durations are shortened to keep `make test` modest (stated per test): a 1.5 s HVT-like
scenario with height steps at 0.5 s and 1.0 s for LCM, 0.6 s for CAN (the CAN side runs
under QEMU TCG at about 1/20 of real time).  `make hil-lcm` / `make hil-can` run the full
30 s HVT.

Needs `make bc_fw core` (the make target test-hil builds them first).
"""
from __future__ import annotations

import json
import os
import re
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest
from hil_proc import last_json as _last_json
from hil_proc import no_leftover_processes  # noqa: F401 - autouse: nothing left running
from hil_proc import report as _report
from hil_proc import run as _run

REPO = Path(__file__).resolve().parents[2]
NETNS_RUN = REPO / "tools" / "netns_run.sh"
VM_RUN = REPO / "tools" / "vm" / "vm_run.sh"
PY = str(Path(sys.executable).absolute())
FW = REPO / "build" / "host" / "bc_fw"
# The VM shares only the repo: files for the CAN checks live under build/.
WORK = REPO / "build" / "test_hil"

SHORT_HVT = textwrap.dedent("""
    kind = "hvt"
    name = "hvt_short"
    duration_s = {dur}
    seed = 3
    [perturbation]
    q_rad = 0.1
    qd_rad_s = 0.1
    [reference]
    height = [[0.0, 0.9], [{t1}, 0.8], [{t2}, 1.0]]
    """)

# Columns that must agree bit for bit between in-process and lock-step LCM runs.
EXACT = ("q", "qd", "q_meas", "qd_meas", "tau", "tau_applied", "com", "mode", "faults",
         "mpc_code", "mpc_iters", "mpc_solved", "alip", "plan")


def _marker(p: subprocess.CompletedProcess, name: str) -> dict:
    for line in p.stdout.splitlines():
        if line.startswith(name + " "):
            return json.loads(line[len(name) + 1:])
    pytest.fail(f"no '{name}' line in the output\n{_report(p)}")


@pytest.fixture(scope="module", autouse=True)
def _built():
    if not FW.exists():
        pytest.fail(f"{FW} is missing: run `make bc_fw` (make test-hil builds it)")


def _scenario(path: Path, dur: float, t1: float, t2: float) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(SHORT_HVT.format(dur=dur, t1=t1, t2=t2))
    return path


def _inproc(scn_path: Path, out: Path) -> None:
    p = _run([PY, "-m", "sim_bridge", "run", str(scn_path), "--out", str(out)], 300)
    assert p.returncode == 0, _report(p)


# ------------------------------------------------------------------ LCM

def test_lcm_lockstep_matches_inproc_bit_for_bit(tmp_path):
    """1.5 s HVT-like run: lock-step over LCM = in-process run, every column bit for bit
    (doubles cross LCM unchanged, and bc_fw is the same core built with the same flags)."""
    scn = _scenario(tmp_path / "hvt_short.toml", 1.5, 0.5, 1.0)
    _inproc(scn, tmp_path / "inproc")
    p = _run([str(NETNS_RUN), PY, "-m", "sim_bridge", "hil", str(scn), "--transport", "lcm",
              "--mode", "lockstep", "--out", str(tmp_path / "lcm"), "--no-plots"], 300)
    assert p.returncode == 0, _report(p)
    res = _last_json(p)
    hil = res["hil"]
    assert hil["lockstep_timeouts"] == 0, hil
    assert hil["firmware"]["steps"] == res["ticks"] == 1500, hil
    rej = hil["firmware"]["rejected"]
    assert not any(rej.values()), rej
    a = np.load(tmp_path / "inproc" / "run.npz")
    b = np.load(tmp_path / "lcm" / "run.npz")
    for k in EXACT:
        assert np.array_equal(a[k], b[k]), (k, np.abs(a[k] - b[k]).max())
    print("lcm lockstep round trip (us):", hil["round_trip_us"])


# RIST start for the real-time test: run index 0 of tests/scenarios/rist.toml (seed 1),
# chosen because the in-process run passes it (checked below; 14 of the 200 starts fail
# in-process, README). 5 s: RIST must settle within 3 s, and
# the last 2 s show that it stays settled.
RIST = REPO / "tests" / "scenarios" / "rist.toml"
RIST_RT_INDEX = 0
RIST_RT_S = 5.0
RT_ATTEMPTS = 3


def _rist_ok(res: dict) -> None:
    """RIST's criteria on a run JSON (SPEC 9; sim_bridge.metrics): settled within 3 s and
    stays settled (|x_c| < 5 mm, |h - h_ref| < 5 mm, |torso - pi/2| < 0.01 rad), clean."""
    assert res["success"] and res["settle_time_s"] <= 3.0, res
    e = res["max_error_after_settle"]
    assert e["x_c_m"] < 5e-3 and e["h_m"] < 5e-3 and e["torso_rad"] < 0.01, e
    assert res["faults"] == 0 and res["foot_violations"] == {"tipped": 0, "slipped": 0}, res
    assert res["joint_limit_hits"] == 0 and res["torque_over_limit"] == 0, res


def _rt_attempt(out: Path, log: Path | None, extra: tuple[str, ...] | list[str] = ()) -> dict:
    """One real-time RIST run over LCM (5 % drops, 2 ms delay); its JSON, summary printed."""
    args = [str(NETNS_RUN), PY, "-m", "sim_bridge", "hil", str(RIST), "--transport", "lcm",
            "--mode", "realtime", "--duration", str(RIST_RT_S), "--run-index",
            str(RIST_RT_INDEX), "--drop", "0.05", "--delay-ms", "2", "--rt-priority", "20",
            "--out", str(out), "--no-plots", *extra]
    p = _run(args + (["--lcm-log", str(log)] if log else []), 300)
    assert p.returncode == 0, _report(p)
    res = _last_json(p)
    hil = res["hil"]
    fw = hil["firmware"]
    print(f"realtime {out.name}: success {res['success']}, faults {res['faults']}, premise "
          f"{hil['realtime_premise']}, scheduling {hil['rt_scheduling']} / firmware "
          f"{fw['realtime']['rt_status']}\n  round trip us {hil['round_trip_us']}\n"
          f"  bench lateness us {hil['bench_tick_lateness_us']}, misses "
          f"{hil['bench_deadline_misses']}\n  firmware {fw['realtime']}\n"
          f"  stale-command holds {hil['stale_command_holds']}, zero-torque ticks "
          f"{hil['zero_torque_ticks']}, injected {hil['faults_injected']['dropped']} "
          f"dropped / {hil['faults_injected']['delayed']} delayed")
    return res


def test_lcm_realtime_faults_rist(tmp_path):
    """RIST start RIST_RT_INDEX, 5 s, in real time over LCM with 5 % of the bench's messages
    dropped and every one delayed 2 ms: it passes RIST's criteria, as the in-process run
    does.

    Real time needs a machine that keeps its 1 ms ticks. The bench and bc_fw run at
    SCHED_FIFO (--rt-priority, when permitted) and the run reports "realtime_premise": each
    side's worst tick lateness under half the core's 20 ms watchdog. bc_fw's watchdog counts
    the ticks it ran without a sample, so a pause of the whole machine (the build VM pauses
    for 20-95 ms every few seconds, docs/hil.md) is not lost input; but the bench's
    emulated plant still runs on with a stale command after such a pause. An attempt that
    kept the premise, or that passed anyway, counts and must pass; up to RT_ATTEMPTS
    attempts, and a skip with the measured stalls if none counted. The criteria are never
    relaxed."""
    inproc = tmp_path / "inproc"
    p = _run([PY, "-m", "sim_bridge", "run", str(RIST), "--duration", str(RIST_RT_S),
              "--seed", str(RIST_RT_INDEX), "--out", str(inproc), "--no-plots"], 300)
    assert p.returncode == 0, _report(p)
    _rist_ok(_last_json(p))
    stalls = []
    for attempt in range(RT_ATTEMPTS):
        res = _rt_attempt(tmp_path / f"rt{attempt}", None)
        if res["success"] or res["hil"]["realtime_premise"]["held"]:
            break
        stalls.append(res["hil"]["realtime_premise"])
    else:
        pytest.skip(f"the machine did not keep 1 ms ticks in {RT_ATTEMPTS} attempts "
                    f"(stalls over half the watchdog): {stalls}")
    hil = res["hil"]
    assert hil["faults_injected"]["dropped"] > 0 and hil["faults_injected"]["delayed"] > 0
    _rist_ok(res)


def test_lcm_realtime_log_replay(tmp_path):
    """The same real-time run, logged, with the logger stalled 150 ms 1000 events in (on
    top of the machine's own pauses): the log keeps every record, the logger reports the
    stall it rode out, and replaying the log into the bench gives the live run.npz
    exactly. (lcm-logger's 30-message queue lost records at such stalls: the test below.)"""
    out, log = tmp_path / "rt", tmp_path / "rt.lcmlog"
    res = _rt_attempt(out, log, ["--logger-stall-ms", "150"])
    lg = res["hil"]["lcm_logger"]
    print("logger:", lg)
    assert lg["end_seen"] and lg["max_tick_gap_ms"] >= 150.0, lg
    assert lg["channels"]["TPM_BENCH"] == res["ticks"], lg
    r = _run([PY, "-m", "sim_bridge", "hil", "replay", str(log), "--scenario", str(RIST),
              "--run-index", str(RIST_RT_INDEX), "--out", str(out / "replay"),
              "--no-plots"], 300)
    assert r.returncode == 0, _report(r)
    rp = _last_json(r)["replay"]
    assert rp["complete"] and rp["records"] == res["ticks"] and rp["seq_gaps"] == 0, rp
    a, b = np.load(out / "run.npz"), np.load(out / "replay" / "run.npz")
    assert [k for k in a.files if not np.array_equal(a[k], b[k])] == []


def test_lcm_logger_stall_with_a_short_queue_loses_records(tmp_path):
    """The check above can fail: with lcm-logger's queue of 30 messages the same 150 ms
    stall (2 s run) loses bench records, and the replay says so."""
    log = tmp_path / "q30.lcmlog"
    p = _run([str(NETNS_RUN), PY, "-m", "sim_bridge", "hil", str(RIST), "--transport", "lcm",
              "--mode", "realtime", "--duration", "2", "--run-index", str(RIST_RT_INDEX),
              "--no-plots", "--lcm-log", str(log), "--log-queue", "30",
              "--logger-stall-ms", "150"], 300)
    assert p.returncode == 0, _report(p)
    res = _last_json(p)
    r = _run([PY, "-m", "sim_bridge", "hil", "replay", str(log), "--no-plots"], 300)
    assert r.returncode == 0, _report(r)
    rp = _last_json(r)["replay"]
    print("queue 30:", res["hil"]["lcm_logger"], rp["records"], rp["seq_gaps"])
    assert rp["records"] < res["ticks"] and rp["seq_gaps"] >= 1, rp


LCM_MALFORMED = textwrap.dedent("""
    import json, math, select, subprocess, sys, time
    sys.path.insert(0, sys.argv[2])
    import lcm, numpy as np, tpm
    from sim_bridge.core import Controller
    lc = lcm.LCM("udpm://239.255.76.67:7667?ttl=0")
    got = {"cmd": [], "status": []}
    lc.subscribe("TPM_CMD", lambda c, d: got["cmd"].append(tpm.joint_command_t.decode(d)))
    lc.subscribe("TPM_STATUS", lambda c, d: got["status"].append(
        tpm.controller_status_t.decode(d)))
    fw = subprocess.Popen([sys.argv[1], "--transport", "lcm"], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    while "ready" not in fw.stderr.readline():
        pass
    def pump(t=0.2):
        end = time.time() + t
        while time.time() < end:
            lc.handle_timeout(20)
    def state(seq, q, qd):
        m = tpm.joint_state_t(); m.utime = seq * 1000; m.seq = seq; m.q = q; m.qd = qd
        return m.encode()
    r = tpm.reference_t(); r.utime = 0; r.h_ref = 0.9; r.torso_ref = math.pi / 2
    r.mode_request = 1
    lc.publish("TPM_REF", r.encode())
    q0 = [0.9381, 1.3832, -0.7505]; qd0 = [0.01, -0.02, 0.03]
    q1 = [0.9382, 1.3831, -0.7504]; qd1 = [0.02, -0.01, 0.02]
    lc.publish("TPM_STATE", state(0, q0, qd0)); pump()
    n0 = len(got["cmd"])
    good = state(5, [0.1, 0.2, 0.3], [0.0, 0.0, 0.0])
    bad_fp = bytes([good[0] ^ 0x40]) + good[1:]
    lc.publish("TPM_STATE", bad_fp)                       # wrong fingerprint
    lc.publish("TPM_STATE", good[:40])                    # truncated
    lc.publish("TPM_STATE", good + b"xx")                 # over-long
    lc.publish("TPM_STATE", good[:3])                     # shorter than a fingerprint
    lc.publish("TPM_STATE", state(6, [float("nan"), 0, 0], [0, 0, 0]))   # NaN
    lc.publish("TPM_STATE", state(7, [20.0, 0, 0], [0, 0, 0]))           # out of range
    lc.publish("TPM_STATE", state(0, [0.5, 0.5, 0.5], [0, 0, 0]))        # duplicate seq
    lc.publish("TPM_STATE", state(-1, [0.5, 0.5, 0.5], [0, 0, 0]))       # older seq
    pump()
    n_after_bad = len(got["cmd"])
    lc.publish("TPM_STATE", state(1, q1, qd1)); pump()
    fw.terminate()
    out, _ = fw.communicate(timeout=10)
    ref = Controller()
    t0 = list(ref.step(0, 0, q0, qd0).tau)
    t1 = list(ref.step(1, 1000, q1, qd1).tau)
    s = got["status"][-1]
    print("RESULT " + json.dumps({
        "n0": n0, "n_after_bad": n_after_bad, "n_end": len(got["cmd"]),
        "seqs": [c.seq for c in got["cmd"]],
        "tau0": list(got["cmd"][0].tau), "tau1": list(got["cmd"][-1].tau),
        "ref0": list(t0), "ref1": list(t1),
        "status": {k: getattr(s, k) for k in ("n_bad_fingerprint", "n_truncated",
                   "n_out_of_range", "n_stale", "n_duplicate", "faults", "mode")},
        "fw": json.loads(out.strip().splitlines()[-1])}))
    """)


def test_lcm_malformed_counted_and_ignored(tmp_path):
    """Wrong fingerprint, truncated, over-long, NaN, out-of-range, duplicate and older seq:
    each counted by reason, no command sent, and the next valid sample gives exactly the
    torque of a controller that never saw them (no state change)."""
    script = tmp_path / "lcm_malformed.py"
    script.write_text(LCM_MALFORMED)
    p = _run([str(NETNS_RUN), PY, str(script), str(FW),
              str(REPO / "build" / "lcmgen" / "python")], 120)
    assert p.returncode == 0, _report(p)
    r = _marker(p, "RESULT")
    assert r["n0"] == 1 and r["n_after_bad"] == 1 and r["n_end"] == 2, r
    assert r["seqs"] == [0, 1], r
    assert r["tau0"] == r["ref0"] and r["tau1"] == r["ref1"], r
    st = r["status"]
    assert st == {"n_bad_fingerprint": 1, "n_truncated": 3, "n_out_of_range": 2,
                  "n_stale": 1, "n_duplicate": 1, "faults": 0, "mode": 2}, st
    rej = r["fw"]["rejected"]
    assert (rej["bad_fingerprint"], rej["truncated"], rej["oversize"]) == (1, 2, 1), rej
    assert r["fw"]["steps"] == 2 and r["fw"]["final_faults"] == 0, r["fw"]


def test_lcm_kill_firmware_zero_torque(tmp_path):
    """Firmware SIGKILLed at 0.3 s of a 0.5 s run: the motors hold the last command for
    their 20 ms timeout, then apply zero torque."""
    scn = _scenario(tmp_path / "hvt_kill.toml", 0.5, 0.2, 0.4)
    p = _run([str(NETNS_RUN), PY, "-m", "sim_bridge", "hil", str(scn), "--transport", "lcm",
              "--kill-firmware-at", "0.3", "--out", str(tmp_path / "kill"), "--no-plots"], 300)
    assert p.returncode == 0, _report(p)
    hil = _last_json(p)["hil"]
    a = np.load(tmp_path / "kill" / "run.npz")
    t, tau = a["t"], a["tau_applied"]
    assert hil["killed_at_s"] == pytest.approx(0.3)
    assert np.all(tau[t >= 0.3 + 0.021] == 0.0)
    assert np.any(tau[(t > 0.25) & (t < 0.3)] != 0.0)
    assert hil["stale_command_holds"] == 20 and hil["zero_torque_ticks"] == 180, hil


# ------------------------------------------------------------------ CAN (one VM boot)

CAN_CHECKS = textwrap.dedent("""
    import json, math, subprocess, sys, time
    import can, cantools, numpy as np
    from sim_bridge.core import Controller
    fw_path, dbc, py, scn, out, scn_kill = sys.argv[1:7]
    db = cantools.database.load_file(dbc)
    # 1. lock-step HVT-like run over vcan0 (the bench emulates the three MIT drivers)
    p = subprocess.run([py, "-m", "sim_bridge", "hil", scn, "--transport", "can",
                        "--out", out, "--no-plots"], capture_output=True, text=True)
    print("HIL_RC " + json.dumps(p.returncode))
    sys.stderr.write(p.stderr[-3000:])
    print("HIL " + p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "HIL {}")
    # 1b. canplayer (can-utils) replays the head of the run's candump log onto vcan0
    bus = can.Bus(interface="socketcan", channel="vcan0")
    head = open(out + "/candump.log").readlines()[:200]   # canplayer has no frame count
    open(out + "/candump_head.log", "w").writelines(head)
    logged = [(int(x.split()[2].split("#")[0], 16), x.split()[2].split("#")[1].upper())
              for x in head]
    cp = subprocess.run(["canplayer", "-I", out + "/candump_head.log", "-t", "-g", "1"],
                        capture_output=True, text=True, timeout=120)
    played = []
    end = time.time() + 30
    while len(played) < len(logged) and time.time() < end:
        f = bus.recv(1.0)
        if f is not None:
            played.append((f.arbitration_id, bytes(f.data).hex().upper()))
    bus.shutdown()
    print("CANPLAYER " + json.dumps({"rc": cp.returncode, "stderr": cp.stderr[-500:],
                                     "same": played == logged, "n": len(played)}))
    # 2. malformed frames, the test acting as the three motors
    bus = can.Bus(interface="socketcan", channel="vcan0")
    fw = subprocess.Popen([fw_path, "--transport", "can"], stdout=subprocess.PIPE,
                          stderr=subprocess.PIPE, text=True)
    entered = set()
    while len(entered) < 3:
        f = bus.recv(10)
        assert f is not None, "no enter frames"
        if bytes(f.data) == b"\\xff" * 7 + b"\\xfc":
            entered.add(f.arbitration_id)
    def send(fid, data):
        bus.send(can.Message(arbitration_id=fid, data=data, is_extended_id=False))
    def replies(q, qd):
        for m in (1, 2, 3):
            send(0x10 + m, db.get_message_by_frame_id(0x10 + m).encode(
                {"motor_id": m, "p": q[m - 1], "v": qd[m - 1], "t": 0.0}))
    def commands(timeout=10):
        got = {}
        end = time.time() + timeout
        while len(got) < 3 and time.time() < end:
            f = bus.recv(0.5)
            if f is not None and f.arbitration_id in (1, 2, 3):
                got[f.arbitration_id] = bytes(f.data)
        return got
    def dq(q, qd):   # what the firmware decodes
        r = [db.get_message_by_frame_id(0x10 + m).decode(db.get_message_by_frame_id(
            0x10 + m).encode({"motor_id": m, "p": q[m - 1], "v": qd[m - 1], "t": 0.0}))
            for m in (1, 2, 3)]
        return [x["p"] for x in r], [x["v"] for x in r]
    ref = db.get_message_by_frame_id(0x20)
    send(0x20, ref.encode({"h_ref": 0.9, "torso_ref": math.pi / 2, "mode_request": 1,
                           "seq": 1}))
    q0, qd0 = [0.9381, 1.3832, -0.7505], [0.01, -0.02, 0.03]
    q1, qd1 = [0.9382, 1.3831, -0.7504], [0.02, -0.01, 0.02]
    replies(q0, qd0)
    c0 = commands()
    good = db.get_message_by_frame_id(0x11).encode({"motor_id": 1, "p": 0.1, "v": 0, "t": 0})
    send(0x11, good[:5])                                  # wrong DLC
    send(0x11, good + b"\\x00\\x00")                         # wrong DLC (8)
    send(0x11, b"\\xff" * 7 + b"\\xfc")                       # special frame on a reply ID
    send(0x01, b"\\xff" * 7 + b"\\xfd")                       # another master: exit motor 1
    send(0x12, bytes([3]) + good[1:])                     # byte 0 disagrees with the ID
    send(0x02, bytes(8))                                  # a command from another master
    time.sleep(0.3)
    extra = commands(0.5)
    replies(q1, qd1)
    c1 = commands()
    fw.terminate()
    exit_frames = set()
    end = time.time() + 3
    while time.time() < end and len(exit_frames) < 3:
        f = bus.recv(0.3)
        if f is not None and bytes(f.data) == b"\\xff" * 7 + b"\\xfd":
            exit_frames.add(f.arbitration_id)
    out_fw, _ = fw.communicate(timeout=10)
    h = ref.decode(ref.encode({"h_ref": 0.9, "torso_ref": math.pi / 2, "mode_request": 1,
                               "seq": 1}))
    ctl = Controller()
    a0, b0 = dq(q0, qd0); a1, b1 = dq(q1, qd1)
    t0 = list(ctl.step(0, 0, a0, b0, h["h_ref"], h["torso_ref"]).tau)
    t1 = list(ctl.step(1, 1000, a1, b1, h["h_ref"], h["torso_ref"]).tau)
    def expect(tau):
        return {m: db.get_message_by_frame_id(m).encode(
            {"p_des": 0.0, "v_des": 0.0, "kp": 0.0, "kd": 0.0,
             "t_ff": float(min(max(tau[m - 1], -250), 250))}) for m in (1, 2, 3)}
    print("MALFORMED " + json.dumps({
        "c0_ok": c0 == expect(t0), "c1_ok": c1 == expect(t1), "extra": len(extra),
        "exit_frames": sorted(exit_frames), "fw": json.loads(out_fw.strip().splitlines()[-1]),
        "c1": {k: v.hex() for k, v in c1.items()},
        "e1": {k: v.hex() for k, v in expect(t1).items()}}))
    # 3. firmware killed mid-run: drivers at zero torque within their timeout
    p = subprocess.run([py, "-m", "sim_bridge", "hil", scn_kill, "--transport", "can",
                        "--kill-firmware-at", "0.2", "--out", out + "_kill",
                        "--no-plots"], capture_output=True, text=True)
    sys.stderr.write(p.stderr[-3000:])
    print("KILL " + (p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "{}"))
    """)


# HVT compressed for the VM (SPEC 9's HVT runs 30 s; TCG runs about 1/20 of real time):
# h_ref 0.9 m, 0.8 m at 0.5 s, 1.0 m at 3.0 s, 5.5 s in all, so each step has its 2 s
# settling window and then 0.5 s of checked tracking ([2.5, 3.0) s and [5.0, 5.5) s).
# From the nominal stance: the first segment is too short for RIST's own 3 s window, and
# RIST-style starts are covered by the LCM tests.
HVT_COMPRESSED = textwrap.dedent("""
    kind = "hvt"
    name = "hvt_compressed"
    duration_s = 5.5
    seed = 3
    [perturbation]
    q_rad = 0.0
    qd_rad_s = 0.0
    [reference]
    height = [[0.0, 0.9], [0.5, 0.8], [3.0, 1.0]]
    """)


@pytest.fixture(scope="module")
def can_run():
    """All CAN checks in one VM boot (about 2-4 min under TCG)."""
    WORK.mkdir(parents=True, exist_ok=True)
    scn = WORK / "hvt_can.toml"
    scn.write_text(HVT_COMPRESSED)
    script = WORK / "can_checks.py"
    script.write_text(CAN_CHECKS)
    out = WORK / "can"
    p = _run([str(VM_RUN), "--timeout", "1200", PY, str(script), str(FW),
              str(REPO / "can" / "tpm.dbc"), PY, str(scn), str(out),
              str(_scenario(WORK / "hvt_kill.toml", 0.5, 0.2, 0.4))], 1500)
    assert p.returncode == 0, _report(p)
    return p, scn, out


def test_can_lockstep_tracks_inproc(can_run, tmp_path):
    """Compressed HVT (HVT_COMPRESSED, 5.5 s) in lock-step over vcan0 with MIT quantisation
    both ways: every step answered, and the trajectory within 5 mrad of the in-process
    one with the same sensor quantisation (the plant's "mit" encoder: the reply frame's
    16/12-bit position and velocity), so what is left is the CAN path and the 12-bit
    torque command. Against an unquantised in-process run the controller's estimators
    (they integrate what they sense) drift 11 mrad apart over the 5.5 s."""
    p, scn, out = can_run
    assert _marker(p, "HIL_RC") == 0, _report(p)
    res = _marker(p, "HIL")
    hil = res["hil"]
    assert hil["lockstep_timeouts"] == 0 and res["ticks"] == 5500, hil
    assert hil["motor_mode_at_end"] == [False, False, False], hil   # exit frames on SIGTERM
    assert not any(hil["firmware"]["rejected"].values()), hil["firmware"]
    mit = tmp_path / "hvt_mit.toml"
    mit.write_text(Path(scn).read_text() + '[plant]\nencoder = "mit"\n')
    _inproc(mit, tmp_path / "inproc")
    a = np.load(tmp_path / "inproc" / "run.npz")
    b = np.load(out / "run.npz")
    err = np.abs(a["q"] - b["q"]).max()
    assert err < 5e-3, err
    print(f"can lockstep: max |q - q_inproc| = {err:.2e} rad; reply->command us:",
          hil["reply_to_command_us"])


def test_can_hvt_criteria(can_run):
    """HVT's criteria over CAN with MIT quantisation, on HVT_COMPRESSED (nominal stance,
    0.9 -> 0.8 m at 0.5 s -> 1.0 m at 3.0 s, 5.5 s): from 2 s after each height step to
    the next, |h - h_ref| < 5 mm and |torso - pi/2| < 0.01 rad (metrics' hvt steps), and
    a clean run (no fault, foot violation, joint or torque limit)."""
    p, _, _ = can_run
    res = _marker(p, "HIL")
    steps = res["steps"]
    assert [s["t_s"] for s in steps] == [0.0, 0.5, 3.0], steps
    assert all(s["ok"] for s in steps[1:]), steps      # steps[0]: 0.5 s < RIST's window
    assert res["faults"] == 0 and res["foot_violations"] == {"tipped": 0, "slipped": 0}, res
    assert res["joint_limit_hits"] == 0 and res["torque_over_limit"] == 0, res
    assert not res["branch_flip"], res
    print("can hvt steps:", [(s["t_s"], s["settle_s"], s["overshoot_m"]) for s in steps])


def test_can_log_and_bus_load(can_run):
    """The run's candump log (DIR/candump.log): cantools decodes every frame with
    can/tpm.dbc, log2asc converts it, canplayer replays it onto vcan0 frame for frame
    (inside the VM); and the JSON's bus load matches the frames of a lock-step tick: three
    8-byte commands (111 bits, 135 with worst-case stuffing), three 6-byte replies (95, 115)
    and one 8-byte status frame (status every tick in lock-step)."""
    p, _, out = can_run
    cp = _marker(p, "CANPLAYER")
    assert cp["rc"] == 0 and cp["same"] and cp["n"] == 200, cp
    log = out / "candump.log"
    n_frames = len(log.read_text().splitlines())
    dec = _run([str(Path(PY).parent / "cantools"), "decode", str(REPO / "can" / "tpm.dbc")],
               300, stdin=log.read_text())
    assert dec.returncode == 0, _report(dec)
    lines = dec.stdout.splitlines()
    decoded = [x for x in lines if re.fullmatch(r"[A-Z][A-Z0-9_]*\(", x)]
    assert sum(" :: " in x or x.endswith(" ::") for x in lines) == n_frames, dec.stdout[:2000]
    assert len(decoded) == n_frames, [x for x in lines if "::" in x and not x.endswith("::")][:5]
    asc = WORK / "candump.asc"
    la = _run(["log2asc", "-I", str(log), "-O", str(asc), "vcan0"], 60)
    assert la.returncode == 0 and asc.stat().st_size > 0, _report(la)
    load = _marker(p, "HIL")["hil"]["can_bus_load"]
    per, ticks = load["per_tick"], load["ticks"]
    assert load["frames"] == n_frames and load["frame_bits_8_bytes"] == [111, 135], load
    for fid in ("0x001", "0x002", "0x003", "0x011", "0x012", "0x013", "0x021"):
        assert ticks <= load["frames_by_id"][fid] <= ticks + 10, load   # + enter/exit/start
    assert per["load"] == pytest.approx((4 * 111 + 3 * 95) / 1000.0, rel=2e-3), load
    assert per["load_worst_stuffing"] == pytest.approx((4 * 135 + 3 * 115) / 1000.0,
                                                       rel=2e-3), load
    print("can bus load (lock-step, status every tick):", per)


def test_can_malformed_frames_counted_and_ignored(can_run):
    """Wrong DLC (short and long), special frames on a reply and a command ID, a reply
    whose byte 0 disagrees with its ID and a foreign command: counted by reason, no
    command sent, and the next reply set gives the command bytes of an untouched
    controller (exactly, the same quantisation on both sides)."""
    p, _, _ = can_run
    r = _marker(p, "MALFORMED")
    assert r["c0_ok"] and r["c1_ok"], r
    assert r["extra"] == 0, r
    assert r["exit_frames"] == [1, 2, 3], r
    rej = r["fw"]["rejected"]
    assert (rej["can_bad_dlc"], rej["can_special"], rej["can_bad_id"],
            rej["can_foreign_cmd"]) == (2, 2, 1, 1), rej
    assert r["fw"]["steps"] == 2 and r["fw"]["final_faults"] == 0, r["fw"]


def test_can_kill_firmware_zero_torque(can_run):
    """Firmware SIGKILLed at 0.2 s (no exit frames): the drivers hold 20 ms, then zero."""
    p, _, out = can_run
    res = _marker(p, "KILL")
    hil = res["hil"]
    a = np.load(Path(str(out) + "_kill") / "run.npz")
    t, tau = a["t"], a["tau_applied"]
    assert hil["killed_at_s"] == pytest.approx(0.2), hil
    assert np.all(tau[t >= 0.2 + 0.021] == 0.0)
    assert hil["zero_torque_ticks"] > 0 and hil["stale_command_holds"] <= 3 * 20, hil
