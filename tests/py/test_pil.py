"""Processor-in-the-loop (docs/pil.md): the controller on the emulated Cortex-M4F (QEMU
mps2-an386, float32), SysTick ISR + background MPC, SLCAN over UART0 to the bench.

- A short RIST run through the CLI (`run --transport pil`): success, no deadline miss, no
  ISR overrun, every tick answered, the firmware's own summary.
- The same run against a host emulation of the board's loop (the core's shared library
  in float32, split form: fast step then MPC step, MIT quantisation both ways through the
  DBC): the trajectories agree (the board and the host differ only in libm and code
  generation).
- Determinism under -icount: two runs give the same firmware timing, count for count.

Run index 7 settles in 0.36 s (in-process and emulated alike), so 1.5 s of simulated time
show success; most RIST runs take longer than 2 s to settle within the 5 mm band once the
MIT protocol's 0.03 rad/s velocity quantum is in the loop (run 0: 2.76 s on the board,
2.1 s emulated, 1.19 s in-process).
"""
from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO))
from sim_bridge.pil import PIL_ELF, PilOptions, PilTransport  # noqa: E402
from sim_bridge.runner import load_scenario, run_scenario  # noqa: E402
from sim_bridge.transport import StepOutput  # noqa: E402

RIST = REPO / "tests" / "scenarios" / "rist.toml"
RUN_INDEX, DURATION = 7, 1.5

pytestmark = pytest.mark.skipif(shutil.which("qemu-system-arm") is None
                                or not PIL_ELF.exists(),
                                reason="qemu-system-arm or the PIL image (make pil-image) missing")


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory) -> tuple[dict, Path]:
    out = tmp_path_factory.mktemp("pil") / "rist"
    p = subprocess.run([sys.executable, "-m", "sim_bridge", "run", str(RIST), "--transport",
                        "pil", "--seed", str(RUN_INDEX), "--duration", str(DURATION),
                        "--no-plots", "--out", str(out)], capture_output=True, text=True,
                       timeout=300, cwd=REPO, stdin=subprocess.DEVNULL)
    assert p.returncode == 0, p.stdout[-3000:] + p.stderr[-3000:]
    return json.loads(p.stdout.strip().splitlines()[-1]), out


def test_pil_rist_short(cli_run):
    """RIST run 7, 1.5 s on the board: success, 1500 ticks each answered in lock-step, no
    deadline miss (every MPC step done before the next interrupt), no ISR overrun; the
    firmware's summary agrees with the per-tick timing frames, and run.json has it all."""
    res, out = cli_run
    pil = res["pil"]
    assert res["success"] and res["ticks"] == 1500, res
    assert pil["ticks"] == 1500 and pil["tick_numbers_in_order"], pil
    assert pil["deadline_misses"] == 0 and pil["isr_overruns"] == 0, pil
    assert pil["no_input_ticks"] == 0 and pil["link"]["lockstep_timeouts"] == 0, pil
    fw = pil["firmware"]
    assert fw["exit_status"] == 0 and fw["steps"] == 1500 and fw["deadline_misses"] == 0, fw
    assert fw["mpc_steps"] == pil["mpc_steps_timed"] == 1499, fw    # the last tick's MPC
    assert fw["rx_bad_lines"] == fw["rx_rejected"] == fw["rx_other"] == 0, fw
    assert fw["isr_counts_max"] * 1e6 / fw["clock_hz"] == pytest.approx(pil["isr_us"]["max"])
    # The whole tick's work fits the 1 ms period with room (here about 0.7 ms).
    assert pil["isr_us"]["max"] + pil["mpc_us"]["max"] < 1000.0, pil
    assert pil["link"]["motor_mode_at_end"] == [False, False, False], pil
    saved = json.loads((out / "run.json").read_text())
    assert saved["pil"]["firmware"] == fw
    print("pil:", {k: pil[k] for k in ("isr_us", "mpc_us", "deadline_misses")},
          "stack", fw["stack_peak_bytes"], "B")


class SplitEmulation:
    """The board's loop on the host: fast step, then the MPC step, float32, with the
    replies and commands quantised through the DBC as the bench and the board do."""

    def __init__(self):
        import cantools
        from sim_bridge.core import Controller
        self.db = cantools.database.load_file(str(REPO / "can" / "tpm.dbc"))
        self.Controller = Controller

    def reset(self, settings) -> None:
        self.c = self.Controller(precision="float")

    def _wire(self, fid: int, values: dict) -> dict:
        m = self.db.get_message_by_frame_id(fid)
        return m.decode(m.encode(values), decode_choices=False)

    def step(self, inp) -> StepOutput:
        q, qd = np.empty(3), np.empty(3)
        for m in range(3):
            r = self._wire(0x11 + m, {"motor_id": m + 1, "p": float(np.clip(inp.q[m], -12.5, 12.5)),
                                      "v": float(np.clip(inp.qd[m], -65, 65)), "t": 0.0})
            q[m], qd[m] = r["p"], r["v"]
        o = self.c.step(inp.seq, inp.seq * 1000, q, qd, inp.h_ref, inp.torso_ref, inp.enable,
                        mode=self.Controller.FAST)
        tau = np.array(o.tau[:])
        mode, faults = int(o.mode), int(o.faults)
        if mode == 2:
            self.c.step(0, 0, q, qd, mode=self.Controller.MPC)
        tau = np.array([self._wire(m + 1, {"p_des": 0.0, "v_des": 0.0, "kp": 0.0, "kd": 0.0,
                                           "t_ff": float(tau[m])})["t_ff"] for m in range(3)])
        return StepOutput(tau=tau, mode=mode, faults=faults)

    def close(self) -> None:
        pass


def test_pil_matches_host_emulation(cli_run, tmp_path):
    """The board's trajectory against the host emulation of its loop: within 5 mrad over
    the run (measured: the same quantised torques for the first 11 ticks, 4.6e-4 rad
    apart at most: newlib's and glibc's float libm differ in the last bit, and a count of
    the MIT quantiser flips)."""
    _, out = cli_run
    scn = load_scenario(RIST, DURATION)
    run_scenario(scn, RUN_INDEX, SplitEmulation(), tmp_path, plots=False)
    a, b = np.load(out / "run.npz"), np.load(tmp_path / "run.npz")
    same = int(np.argmax(np.any(a["tau"] != b["tau"], axis=1))) \
        if np.any(a["tau"] != b["tau"]) else len(a["tau"])
    err = float(np.abs(a["q"] - b["q"]).max())
    print(f"pil vs host emulation: identical torques for {same} ticks, max |dq| {err:.2e} rad")
    assert same >= 1 and err < 5e-3, (same, err)


def _timing(duration: float) -> list:
    scn = load_scenario(RIST, duration)
    tr = PilTransport(scn.controller, PilOptions())
    try:
        run_scenario(scn, 0, tr, None, plots=False)
    finally:
        tr.close()
    return list(tr.timing)


def test_pil_deterministic():
    """-icount and the stopped clock during the exchange make the firmware's own timing a
    function of the run alone: two runs, the same ISR and MPC counts every tick."""
    t1, t2 = _timing(0.3), _timing(0.3)
    assert len(t1) == 300 and t1 == t2
    assert len({x[1] for x in t1 if x[1]}) > 1         # the MPC's time does vary by tick
