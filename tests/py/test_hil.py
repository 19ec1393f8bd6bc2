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
import subprocess
import sys
import textwrap
from pathlib import Path

import numpy as np
import pytest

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


def _run(args: list[str], timeout: float) -> subprocess.CompletedProcess:
    try:
        p = subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                           stdin=subprocess.DEVNULL, cwd=REPO)
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"{' '.join(args)} timed out\nstdout: {e.stdout!r}\nstderr: {e.stderr!r}")
    return p


def _report(p: subprocess.CompletedProcess) -> str:
    return (f"command: {' '.join(map(str, p.args))}\nexit status: {p.returncode}\n"
            f"--- stdout ---\n{p.stdout[-6000:]}\n--- stderr ---\n{p.stderr[-6000:]}")


def _last_json(p: subprocess.CompletedProcess) -> dict:
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    pytest.fail(f"no JSON line in the output\n{_report(p)}")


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
    t0 = ref.step(0, 0, q0, qd0)[:3].copy()
    t1 = ref.step(1, 1000, q1, qd1)[:3].copy()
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
    fw_path, dbc, py, scn, out = sys.argv[1:6]
    db = cantools.database.load_file(dbc)
    # 1. lock-step HVT-like run over vcan0 (the bench emulates the three MIT drivers)
    p = subprocess.run([py, "-m", "sim_bridge", "hil", scn, "--transport", "can",
                        "--out", out, "--no-plots"], capture_output=True, text=True)
    print("HIL_RC " + json.dumps(p.returncode))
    sys.stderr.write(p.stderr[-3000:])
    print("HIL " + p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "HIL {}")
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
    t0 = ctl.step(0, 0, a0, b0, h["h_ref"], h["torso_ref"])[:3].copy()
    t1 = ctl.step(1, 1000, a1, b1, h["h_ref"], h["torso_ref"])[:3].copy()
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
    p = subprocess.run([py, "-m", "sim_bridge", "hil", scn, "--transport", "can",
                        "--duration", "0.5", "--kill-firmware-at", "0.2", "--out", out + "_kill",
                        "--no-plots"], capture_output=True, text=True)
    sys.stderr.write(p.stderr[-3000:])
    print("KILL " + (p.stdout.strip().splitlines()[-1] if p.stdout.strip() else "{}"))
    """)


@pytest.fixture(scope="module")
def can_run():
    """All CAN checks in one VM boot (about 60-120 s under TCG)."""
    WORK.mkdir(parents=True, exist_ok=True)
    scn = _scenario(WORK / "hvt_can.toml", 0.6, 0.2, 0.4)
    script = WORK / "can_checks.py"
    script.write_text(CAN_CHECKS)
    out = WORK / "can"
    p = _run([str(VM_RUN), "--timeout", "1200", PY, str(script), str(FW),
              str(REPO / "can" / "tpm.dbc"), PY, str(scn), str(out)], 1500)
    assert p.returncode == 0, _report(p)
    return p, scn, out


def test_can_lockstep_tracks_inproc(can_run, tmp_path):
    """0.6 s HVT-like run in lock-step over vcan0 with MIT quantisation both ways: every
    step answered, and the trajectory within 5 mrad of the in-process one."""
    p, scn, out = can_run
    assert _marker(p, "HIL_RC") == 0, _report(p)
    res = _marker(p, "HIL")
    hil = res["hil"]
    assert hil["lockstep_timeouts"] == 0 and res["ticks"] == 600, hil
    assert hil["motor_mode_at_end"] == [False, False, False], hil   # exit frames on SIGTERM
    assert not any(hil["firmware"]["rejected"].values()), hil["firmware"]
    _inproc(scn, tmp_path / "inproc")
    a = np.load(tmp_path / "inproc" / "run.npz")
    b = np.load(out / "run.npz")
    err = np.abs(a["q"] - b["q"]).max()
    assert err < 5e-3, err
    print(f"can lockstep: max |q - q_inproc| = {err:.2e} rad; reply->command us:",
          hil["reply_to_command_us"])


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
