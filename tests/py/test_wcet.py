"""Quick check of the WCET pipeline (make wcet-quick): a 200-tick corpus replayed on the
M4F float32 and M7 float64 images under QEMU with the instruction-count plugin.

Checks that the pipeline runs and that the report's fields exist and are sane; it does
not enforce the budgets (that is `make wcet` on the full corpus).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(ROOT / "tools" / "wcet"))
import qemu_insn  # noqa: E402

REPORT = ROOT / "build" / "wcet-quick" / "report.json"
CORPUS = ROOT / "build" / "wcet-quick" / "corpus.json"
FIELDS = ("tick_max_insns", "tick_p99_insns", "mpc_max_insns", "idqp_max_insns",
          "static_bound_insns", "stack_bytes", "ram_bytes", "text_bytes", "max_torque_diff_nm")

pytestmark = pytest.mark.skipif(not qemu_insn.tools_available(),
                                reason="qemu-system-arm / arm-none-eabi binutils missing")


@pytest.fixture(scope="module")
def report() -> dict:
    env = {k: v for k, v in os.environ.items() if k not in ("MAKEFLAGS", "MFLAGS", "MAKELEVEL")}
    subprocess.run(["make", "-s", "wcet-quick"], cwd=ROOT, env=env, check=True,
                   stdout=subprocess.DEVNULL)
    return json.loads(REPORT.read_text())


def test_report_fields(report: dict) -> None:
    assert isinstance(report["pass"], bool)
    assert report["pass"] == (not report["violations"])
    assert set(report["targets"]) == {"m4f-f32", "m7-f64"}
    corpus = json.loads(CORPUS.read_text())
    assert report["corpus_ticks"] == len(corpus["labels"]) == 200
    for name, t in report["targets"].items():
        for f in FIELDS:
            assert f in t, (name, f)
        assert t["real_bytes"] == (4 if name == "m4f-f32" else 8)
        assert t["ticks"] == 200


def test_numbers_sane(report: dict) -> None:
    for name, t in report["targets"].items():
        # The tick contains the regions; the MPC dominates a tick that re-solves it.
        assert 0 < t["est_max_insns"] < t["tick_max_insns"]
        assert 0 < t["idqp_max_insns"] < t["tick_max_insns"]
        assert 0 < t["mpc_max_insns"] < t["tick_max_insns"] < 5_000_000
        assert t["tick_p99_insns"] <= t["tick_max_insns"]
        r = t["regions"]["tick"]
        assert r["mean"] <= r["p99"] <= r["max"]
        assert r["worst"]["scenario"] and "t_s" in r["worst"]
        # The static bound covers every measured tick; one iteration costs something.
        b = t["bound"]
        assert b["cap"] >= 1 and b["iter_max_insns"] > 0
        assert t["static_bound_insns"] >= t["tick_max_insns"]
        assert t["mpc_every_balance_tick"] and t["balance_ticks"] > 0
        # Stack: the static call-graph depth and the painted mark are close and bounded.
        assert 100 < t["stack_static_bytes"] < 8192
        assert 100 < t["stack_measured_bytes"] < 8192
        assert t["stack_bytes"] == max(t["stack_static_bytes"], t["stack_measured_bytes"])
        assert t["stack"]["path"][0] == "bc_ctrl_step"
        # The controller instance dominates the RAM; the code is a few KiB.
        assert t["ctrl_state_bytes"] <= t["ram_bytes"] < 65536
        assert 1024 < t["text_bytes"] < 262144
        # Same inputs, same algorithm: the torques agree with the host builds.
        assert t["torque_excess_same_prec_nm"] < (1e-2 if name == "m4f-f32" else 1e-6)
        if name == "m7-f64":
            assert t["max_torque_diff_same_prec_nm"] < 1e-6
        assert t["max_torque_diff_nm"] < 250.0
    # float64 uses more controller state than float32.
    assert (report["targets"]["m7-f64"]["ctrl_state_bytes"]
            > report["targets"]["m4f-f32"]["ctrl_state_bytes"])


def test_ticks_csv(report: dict) -> None:
    for name in report["targets"]:
        lines = (REPORT.parent / f"ticks_{name}.csv").read_text().splitlines()
        assert len(lines) == 201 and lines[0].startswith("tick,scenario,window,t_s")


def test_rounding_envelope_excess() -> None:
    """The same-precision check passes a difference inside twice the host's rounding
    envelope (nearby ticks of the same window) and flags one outside it."""
    import wcet
    labels = [dict(scenario="s", window=0 if i < 20 else 1, t_s=i * 1e-3) for i in range(40)]
    host = [[1.0, 2.0, 3.0] for _ in range(40)]
    env = [[1e-3, 1e-3, 1e-3] for _ in range(40)]
    env[10] = [0.1, 0.1, 0.1]            # a flickering, ill-conditioned tick
    env[19] = [0.1, 0.1, 0.1]            # the last of window 0

    def ticks(off: dict[int, float]) -> list:
        return [wcet.TickOut(1, 2, 1, 2, 1, 0, [1.0 + off.get(i, 0.0), 2.0, 3.0])
                for i in range(40)]
    # 0.15 N m three ticks after the spiky one: inside 2 x 0.1
    assert wcet._excess(ticks({13: 0.15}), host, env, labels)["max_nm"] <= 0.0
    # 0.05 N m where the envelope is 1e-3: more than 5 ticks from a spike, or 1 tick from
    # one in another window
    r = wcet._excess(ticks({30: 0.05}), host, env, labels)
    assert abs(r["max_nm"] - (0.05 - 2e-3)) < 1e-12 and r["worst"]["tick"] == 30
    assert wcet._excess(ticks({20: 0.05}), host, env, labels)["max_nm"] > 0.04
    assert wcet._excess(ticks({18: 0.05}), host, env, labels)["max_nm"] <= 0.0
    # double: no envelope, the plain difference
    assert abs(wcet._excess(ticks({3: 1e-5}), host, None, labels)["max_nm"] - 1e-5) < 1e-15


def test_cycles_beside_instructions(report: dict) -> None:
    """The M4F target has the plugin's cycle model beside every instruction figure: at
    least one cycle per instruction, the refill-1 figure below the refill-3 one, the
    static bound above the measured max; the M7 has none (no model for a dual-issue core)."""
    t = report["targets"]["m4f-f32"]
    for r in ("tick", "mpc", "idqp", "est"):
        assert t[f"{r}_max_cycles"] >= t[f"{r}_max_insns"], r
    assert t["tick_max_insns"] < t["tick_max_cycles_refill1"] <= t["tick_max_cycles"]
    assert t["static_bound_cycles"] >= t["tick_max_cycles"]
    assert t["cycle_model"]["refill"] == 3
    assert "tick_max_cycles" not in report["targets"]["m7-f64"]


def _pil_run(isr_max: float, task_max: float, misses: int, over_tick: int) -> dict:
    return {"pil": {"deadline_misses": misses, "cycles": {
        "isr": {"cycles": {"max": isr_max}}, "task": {"cycles": {"max": task_max}},
        "task_steps_over_tick_at_cpu_hz": over_tick}}}


def test_check_pil_budgets() -> None:
    """make pil holds each run to the split form's budgets (SPEC 10: interrupt <= 25 % of
    the 1 ms tick at 168 MHz, MPC task <= 5 ms, no deadline miss, on the board's clock nor
    by the cycle model). Before, nothing read them: RIST run 0 passed make pil with 9035 of
    9999 MPC steps past the 168 MHz tick by the model."""
    import wcet
    budgets = json.loads((ROOT / "budgets" / "wcet_budgets.json").read_text())
    lim = budgets["pil"]
    assert lim == {"isr_max_cycles": 42000, "task_max_cycles": 840000, "deadline_misses": 0}
    good = {"runs": {"rist": _pil_run(17459, 69907, 0, 0), "push": _pil_run(22604, 66297, 0, 0)}}
    assert wcet.check_pil(good, budgets) == []
    for run, what in ((_pil_run(42001, 1e5, 0, 0), "isr_max_cycles"),
                      (_pil_run(2e4, 840001, 0, 0), "task_max_cycles"),
                      (_pil_run(2e4, 1e5, 1, 0), "deadline_misses ="),
                      (_pil_run(2e4, 192255, 0, 9035), "deadline_misses_at_cpu_hz")):
        broken = wcet.check_pil({"runs": {"rist": run}}, budgets)
        assert len(broken) == 1 and what in broken[0], broken
    assert wcet.check_pil({"runs": {}}, budgets) == ["pil: no runs"]
    assert wcet.check_pil({"runs": {"rist": {"pil": {}}}}, budgets)  # no cycles: broken
