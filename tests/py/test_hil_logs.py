"""HIL logs (SPEC 7, 8): an LCM run recorded by the bench's logger replays into the bench
(`python -m sim_bridge hil replay LOG`) and gives the live run's run.npz; the CAN frame log
is candump -l format and its bus load is counted per classic CAN frame.

The LCM run is the 1.5 s HVT-like scenario of tests/py/test_hil.py (steps at 0.5 s and
1.0 s), inside tools/netns_run.sh. The CAN log of a real run (cantools, log2asc, canplayer)
is checked in tests/py/test_hil.py, next to the VM run that writes it.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import can
import numpy as np
import pytest
from hil_proc import last_json as _last_json
from hil_proc import no_leftover_processes  # noqa: F401 - autouse: nothing left running
from hil_proc import report as _report
from hil_proc import TOKEN, leftovers
from hil_proc import run as _run

from sim_bridge.hil.can_transport import can_bus_load, can_frame_bits
from sim_bridge.hil.lcm_types import BenchRecord, import_tpm

REPO = Path(__file__).resolve().parents[2]
NETNS_RUN = REPO / "tools" / "netns_run.sh"
PY = str(Path(sys.executable).absolute())
FW = REPO / "build" / "host" / "bc_fw"

SHORT_HVT = textwrap.dedent("""
    kind = "hvt"
    name = "hvt_short"
    duration_s = 1.5
    seed = 3
    [perturbation]
    q_rad = 0.1
    qd_rad_s = 0.1
    [reference]
    height = [[0.0, 0.9], [0.5, 0.8], [1.0, 1.0]]
    """)
# Metadata that names the scenario, absent from a log replayed without --scenario.
META = ("seed", "scenario_seed")


def _differing(a, b, skip=()) -> list[str]:
    return [k for k in a.files if k not in skip
            and not (k in b.files and a[k].shape == b[k].shape and np.array_equal(a[k], b[k]))]


def test_lcm_log_replay_matches_live(tmp_path):
    """1.5 s lock-step run over LCM, logged: `hil replay` gives the live
    run.npz bit for bit (every column), with or without the scenario file; read from the
    standard channels only (as a log of another bench), everything but mpc_solved (not on
    the wire) still matches."""
    if not FW.exists():
        pytest.fail(f"{FW} is missing: run `make bc_fw`")
    scn = tmp_path / "hvt_short.toml"
    scn.write_text(SHORT_HVT)
    log = tmp_path / "run.lcmlog"
    # One run: the logger's queue rides out this machine's stalls (docs/hil.md), so the log
    # must be complete (lcm-logger's 30-message queue once needed up to 5 attempts here).
    p = _run([str(NETNS_RUN), PY, "-m", "sim_bridge", "hil", str(scn), "--transport",
              "lcm", "--out", str(tmp_path / "live"), "--no-plots", "--lcm-log", str(log)],
             300)
    assert p.returncode == 0, _report(p)
    assert _last_json(p)["hil"]["lockstep_timeouts"] == 0
    probe = _run([PY, "-m", "sim_bridge", "hil", "replay", str(log), "--out",
                  str(tmp_path / "probe"), "--no-plots"], 300)
    assert probe.returncode == 0, _report(probe)
    rp = _last_json(probe)["replay"]
    assert rp["complete"] and rp["records"] == 1500 and rp["seq_gaps"] == 0, rp
    live = np.load(tmp_path / "live" / "run.npz")
    for name, extra, skip in (("scn", ["--scenario", str(scn)], ()),
                              ("bare", [], META),
                              ("channels", ["--scenario", str(scn), "--ignore-bench"],
                               ("mpc_solved",))):
        out = tmp_path / f"replay_{name}"
        r = _run([PY, "-m", "sim_bridge", "hil", "replay", str(log), "--out", str(out)]
                 + extra + (["--no-plots"] if name != "scn" else []), 300)
        assert r.returncode == 0, _report(r)
        res = _last_json(r)
        rp = res["replay"]
        assert rp["complete"] and rp["records"] == 1500 and rp["seq_gaps"] == 0, rp
        assert rp["max_abs_q_meas_diff"] == 0.0, rp
        assert _differing(live, np.load(out / "run.npz"), skip) == [], name
    assert (tmp_path / "replay_scn" / "run.json").exists()
    assert res["replay"]["source"] == "state/cmd"
    assert any(f.endswith(".png") for f in
               json.loads((tmp_path / "replay_scn" / "run.json").read_text())["files"]["plots"])


def test_can_frame_bits_and_bus_load(tmp_path):
    """Classic CAN base frames: 47 + 8n bits with the 3-bit interframe space, plus at most
    floor((34 + 8n - 1) / 4) stuff bits; the load of a synthetic 1 kHz log of one tick's
    frames (3 commands, 3 replies, 1 status) per millisecond."""
    assert can_frame_bits(8) == (111, 135) and can_frame_bits(6) == (95, 115)
    assert can_frame_bits(0) == (47, 55)
    # written as the CAN transport writes its log: python-can's CanutilsLogWriter, with the
    # direction (T: the bench's replies, R: the firmware's frames)
    log = tmp_path / "candump.log"
    with can.CanutilsLogWriter(log, channel="vcan0") as w:
        for k in range(100):
            t = 1700000000.0 + k * 1e-3
            frames = ([(t + 1e-5 * m, m, "7FFF7FF000000800", True) for m in (1, 2, 3)]
                      + [(t + 5e-4 + 1e-5 * m, 0x10 + m, "017FFF7FF800", False)
                         for m in (1, 2, 3)] + [(t + 6e-4, 0x21, "0200000000000000", True)])
            for ts, fid, data, rx in frames:
                w.on_message_received(can.Message(timestamp=ts, arbitration_id=fid,
                                                  data=bytes.fromhex(data), is_rx=rx,
                                                  is_extended_id=False))
    assert log.read_text().splitlines()[3] == "(1700000000.000510) vcan0 011#017FFF7FF800 T"
    with can.CanutilsLogReader(log) as reader:
        frames = [(f.timestamp, f.channel, f.arbitration_id, bytes(f.data)) for f in reader]
    assert frames[3][1:] == ("vcan0", 0x011, bytes.fromhex("017FFF7FF800"))
    assert frames[3][0] == pytest.approx(1700000000.00051, abs=1e-6)
    b = can_bus_load(log, ticks=100)
    assert b["frames"] == 700 and b["frames_by_id"]["0x013"] == 100
    assert b["per_tick"]["bits"] == 4 * 111 + 3 * 95
    assert b["per_tick"]["load"] == pytest.approx(0.729)
    assert b["per_tick"]["load_worst_stuffing"] == pytest.approx(0.885)
    span = frames[-1][0] - frames[0][0]
    assert b["wall_clock"]["span_s"] == pytest.approx(span)
    assert b["wall_clock"]["load"] == pytest.approx(72900 / span / 1e6)


def test_bench_record_is_the_lcm_type():
    """The <prefix>BENCH record is lcm/tpm/bench_record_t.lcm (one source for its wire
    format): BenchRecord encodes to that type, field for field, and back; anything else
    (cut short, another type) is refused with ValueError."""
    import dataclasses
    tpm = import_tpm()
    assert [f.name for f in dataclasses.fields(BenchRecord)] == \
        list(tpm.bench_record_t.__slots__)
    r = BenchRecord(seq=7, t_s=0.007, q=np.array([0.9, 1.4, -0.75]), qd=np.array([0.1, 0, 0]),
                    tau=np.array([-35.5, 250.0, 0.25]), h_ref=0.8, torso_ref=1.5, enable=True,
                    fresh=False, mode=3, faults=0x80000005, mpc_code=-2, mpc_iters=9,
                    mpc_grad_norm=1e-7, mpc_solved=True, solve_us=12.5,
                    alip=np.array([0.01, -1.75]), plan=np.array([-1.5, 12.0]))
    data = r.encode()
    m = tpm.bench_record_t.decode(data)
    assert (m.seq, m.mode, m.faults & 0xFFFFFFFF, list(m.tau)) == (7, 3, 0x80000005,
                                                                    [-35.5, 250.0, 0.25])
    back = BenchRecord.decode(data)
    for f in dataclasses.fields(BenchRecord):
        a, b = getattr(r, f.name), getattr(back, f.name)
        assert np.array_equal(a, b) and type(a) is type(b), f.name
    for bad in (data[:-1], tpm.joint_state_t().encode()):
        with pytest.raises(ValueError):
            BenchRecord.decode(bad)


def test_timeout_ends_the_whole_process_group():
    """A command that times out is killed with everything it started (here a background
    sleep its shell would leave behind)."""
    with pytest.raises(pytest.fail.Exception, match="timed out"):
        _run(["bash", "-c", "sleep 60 & sleep 60"], 1.0)
    assert leftovers() == []


def test_bench_killed_its_children_die_too(tmp_path):
    """SIGKILL the bench (as a timeout would) in the middle of a logged real-time run: the
    firmware and the logger it started die with it (PR_SET_PDEATHSIG), leaving nothing
    bound to the multicast group."""
    if not FW.exists():
        pytest.fail(f"{FW} is missing: run `make bc_fw`")
    env = dict(os.environ, **dict([TOKEN.split("=", 1)]))
    log = tmp_path / "killed.lcmlog"
    p = subprocess.Popen([str(NETNS_RUN), PY, "-m", "sim_bridge", "hil",
                          str(REPO / "tests" / "scenarios" / "rist.toml"), "--transport", "lcm",
                          "--mode", "realtime", "--duration", "30", "--no-plots",
                          "--lcm-log", str(log)], cwd=REPO, env=env,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                         start_new_session=True)
    try:
        end = time.monotonic() + 60
        while time.monotonic() < end and not (
                any("bc_fw" in x for x in leftovers())
                and any("lcm_logger" in x for x in leftovers())):
            assert p.poll() is None, "the bench exited before its children started"
            time.sleep(0.1)
        kids = [x for x in leftovers() if "bc_fw" in x or "lcm_logger" in x]
        assert len(kids) >= 2, leftovers()
        os.kill(p.pid, signal.SIGKILL)          # the bench only, not its group
        p.wait()
        end = time.monotonic() + 5
        while (left := leftovers()) and time.monotonic() < end:
            time.sleep(0.1)
        assert left == [], f"left running after the bench was killed: {left}"
    finally:
        if p.poll() is None:
            p.kill()
        try:
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
