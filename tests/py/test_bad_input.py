"""Bad input to the controller (SPEC sections 6 and 7), and bad code to the core-object checker.

Controller: NaN, Inf, huge values, stale time stamps, out-of-order and duplicate sequence
numbers, each fed once to a Controller in BALANCE, are rejected with the right reason and
counted, change no state and hold the last torque: no fault. The same sample reject_max
(20) times in a row is a persistent problem: a latched fault with the right bit, damping
torque of the last valid sample, still latched on later good input, cleared by reset()
(FAULT -> STANDBY -> BALANCE). The watchdog latches when no input arrives for longer than
20 ms.

Checker: tools/check_core_objects.py must fail on tiny objects that call malloc / printf /
exit, recurse (directly or across objects) or use a VLA, and pass a clean one.
"""
from __future__ import annotations

import math
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from sim_bridge import core

REPO = Path(__file__).resolve().parents[2]
sys.path.insert(0, str(REPO / "tools"))
import check_core_objects as cco  # noqa: E402

TAU_MAX = 250.0
F_INPUT, F_SEQ, F_STALE, F_WATCHDOG = 0x01, 0x02, 0x04, 0x08
R_NONE, R_NONFINITE, R_RANGE, R_SEQ, R_STALE = 0, 1, 2, 3, 4
MODE_STANDBY, MODE_BALANCE, MODE_FAULT = 1, 2, 3
REJ_NAME = {R_NONFINITE: "nonfinite", R_RANGE: "range", R_SEQ: "seq", R_STALE: "stale"}
PRECISIONS = ("double", "float")
QD_GOOD = np.array([0.01, -0.02, 0.015])  # small, so the FAULT damping torque is not 0
REJECT_MAX = 20  # bc_ctrl_cfg_default: bad samples in a row before FAULT


class Feed:
    """A Controller and the sequence/time of its last good sample."""

    def __init__(self, prec: str) -> None:
        self.c = core.Controller(prec)
        self.q = core.stance(0.9, prec)
        self.seq, self.t = 0, 0

    def good(self, enable: bool = True, gap: int = 1) -> dict:
        self.seq += gap
        self.t += 1000 * gap
        return self.raw(self.seq, self.t, self.q, QD_GOOD, enable=enable)

    def raw(self, seq: int, t: int, q, qd, h_ref: float = 0.9, th_ref: float = math.pi / 2,
            enable: bool = True, mode: int = 0) -> dict:
        o = self.c.unpack(self.c.step(seq, t, q, qd, h_ref, th_ref, enable, mode))
        assert np.all(np.isfinite(o["tau"])), o
        assert np.all(np.abs(o["tau"]) <= TAU_MAX), o
        return o


def balancing(prec: str) -> Feed:
    f = Feed(prec)
    for _ in range(30):
        o = f.good()
    assert o["mode"] == MODE_BALANCE and o["faults"] == 0 and o["reject"] == R_NONE, o
    return f


def bad_cases(prec: str) -> list[tuple[str, dict, int, int]]:
    """(name, step arguments relative to the last good sample, reason, fault bit)."""
    huge_reason = R_RANGE if prec == "double" else R_NONFINITE  # 1e300 -> inf in float
    return [
        ("nan q", dict(q=[math.nan, 0, 0]), R_NONFINITE, F_INPUT),
        ("inf qd", dict(qd=[0, math.inf, 0]), R_NONFINITE, F_INPUT),
        ("-inf q", dict(q=[0, 0, -math.inf]), R_NONFINITE, F_INPUT),
        ("nan h_ref", dict(h_ref=math.nan), R_NONFINITE, F_INPUT),
        ("nan th_ref", dict(th_ref=math.nan), R_NONFINITE, F_INPUT),
        ("huge q 1e6 rad", dict(q=[1e6, 1.38, -0.75]), R_RANGE, F_INPUT),
        ("huge qd 1e6 rad/s", dict(qd=[0, 0, -1e6]), R_RANGE, F_INPUT),
        ("q 1e300", dict(q=[0.9, 1e300, -0.75]), huge_reason, F_INPUT),
        ("h_ref out of range", dict(h_ref=2.0), R_RANGE, F_INPUT),
        ("th_ref out of range", dict(th_ref=0.0), R_RANGE, F_INPUT),
        ("stale time stamp", dict(dseq=1, dt=0), R_STALE, F_STALE),
        ("time going back", dict(dseq=1, dt=-5000), R_STALE, F_STALE),
        ("out-of-order seq", dict(dseq=-1, dt=1000), R_SEQ, F_SEQ),
        ("duplicate", dict(dseq=0, dt=0), R_SEQ, F_SEQ),
        ("seq far behind", dict(dseq=-1000, dt=1000), R_SEQ, F_SEQ),
    ]


def bad_step(f: Feed, args: dict) -> dict:
    """One bad sample relative to the last good one (args: a bad_cases entry's)."""
    a = dict(args)
    dseq, dt = a.pop("dseq", 1), a.pop("dt", 1000)
    kw = dict(q=f.q, qd=QD_GOOD)
    kw.update(a)
    return f.raw(f.seq + dseq, f.t + dt, **kw)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_bad_input_once_is_counted_and_held(prec: str) -> None:
    for name, args, reason, _ in bad_cases(prec):
        f = balancing(prec)
        held = f.good()["tau"]
        before = f.c.rejects()
        o = bad_step(f, args)
        what = f"{prec} {name}: {o}"
        assert o["mode"] == MODE_BALANCE and o["faults"] == 0, what
        assert o["reject"] == reason, what
        after = f.c.rejects()
        expect = dict(before)
        expect[REJ_NAME[reason]] += 1
        assert after == expect, f"{what}: rejects {before} -> {after}"
        # the last good tick's torque, held; nothing from the bad sample
        np.testing.assert_array_equal(o["tau"], held, err_msg=what)
        o = f.good()
        assert o["mode"] == MODE_BALANCE and o["faults"] == 0 and o["reject"] == 0, what
        assert np.abs(o["tau"][1]) > 50.0, o  # balancing torques (knee holds gravity)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_persistent_bad_input_latches_and_reset_clears(prec: str) -> None:
    for name, args, reason, bit in bad_cases(prec):
        f = balancing(prec)
        held = f.good()["tau"]
        for k in range(REJECT_MAX - 1):
            o = bad_step(f, args)
            assert o["mode"] == MODE_BALANCE and o["faults"] == 0, f"{prec} {name} #{k}: {o}"
            np.testing.assert_array_equal(o["tau"], held)
        o = bad_step(f, args)
        what = f"{prec} {name}: {o}"
        assert o["mode"] == MODE_FAULT, what
        assert o["faults"] == bit, what
        assert o["reject"] == reason, what
        assert f.c.rejects()[REJ_NAME[reason]] == REJECT_MAX, what
        # damping torque of the last valid sample, not anything from the bad ones
        np.testing.assert_allclose(o["tau"], -20.0 * QD_GOOD, rtol=1e-5, err_msg=what)
        # latched on later good input
        for _ in range(5):
            o = f.good(gap=3)
            assert o["mode"] == MODE_FAULT and o["faults"] == bit and o["reject"] == 0, \
                f"{prec} {name} after good input: {o}"
        # reset: FAULT -> STANDBY; then BALANCE again on good input
        f.c.reset()
        o = f.good(enable=False)
        assert o["mode"] == MODE_STANDBY and o["faults"] == 0, f"{prec} {name} reset: {o}"
        for _ in range(3):
            o = f.good()
        assert o["mode"] == MODE_BALANCE and o["faults"] == 0 and o["reject"] == 0, \
            f"{prec} {name} re-enable: {o}"
        assert np.abs(o["tau"][1]) > 50.0, o  # balancing torques again (knee holds gravity)


@pytest.mark.parametrize("prec", PRECISIONS)
def test_bad_input_in_standby(prec: str) -> None:
    """Held in STANDBY too (damping of the last valid sample); a stream of them latches."""
    f = Feed(prec)
    o = f.good(enable=False)
    assert o["mode"] == MODE_STANDBY
    for k in range(REJECT_MAX):
        o = f.raw(f.seq + 1, f.t + 1000, [math.nan] * 3, QD_GOOD, enable=False)
        assert o["reject"] == R_NONFINITE, o
        np.testing.assert_allclose(o["tau"], -20.0 * QD_GOOD, rtol=1e-5)
        if k < REJECT_MAX - 1:
            assert o["mode"] == MODE_STANDBY and o["faults"] == 0, (k, o)
    assert o["mode"] == MODE_FAULT and o["faults"] == F_INPUT, o


@pytest.mark.parametrize("prec", PRECISIONS)
def test_watchdog(prec: str) -> None:
    f = balancing(prec)
    t0 = f.t
    held = None
    for dt in range(1000, 20001, 1000):  # up to exactly 20 ms: still BALANCE (holds)
        o = f.raw(0, t0 + dt, f.q, QD_GOOD, mode=core.Controller.NO_INPUT)
        assert o["mode"] == MODE_BALANCE and o["faults"] == 0, (dt, o)
        held = o["tau"] if held is None else held
        np.testing.assert_array_equal(o["tau"], held)
    o = f.raw(0, t0 + 21000, f.q, QD_GOOD, mode=core.Controller.NO_INPUT)
    assert o["mode"] == MODE_FAULT and o["faults"] == F_WATCHDOG, o
    np.testing.assert_allclose(o["tau"], -20.0 * QD_GOOD, rtol=1e-5)
    o = f.good(gap=25)
    assert o["mode"] == MODE_FAULT and o["faults"] == F_WATCHDOG, o
    f.c.reset()
    o = f.good(enable=False)
    assert o["mode"] == MODE_STANDBY and o["faults"] == 0, o
    o = f.good()
    assert o["mode"] == MODE_BALANCE and o["faults"] == 0, o


@pytest.mark.parametrize("prec", PRECISIONS)
@pytest.mark.parametrize("gain,value,field", [
    ("w_du", 0.0, "idqp.w_du"),              # G singular
    ("rec_cp_hi", 0.06, "rec_cp_hi"),        # = rec_cp_lo: the band divides by 0
    ("iters", 3, "mpc_iters_tick"),          # beyond the WCET's cap
    ("w_ua_rec", -1.0, "idqp.w_h/w_t/w_l/w_ua/w_t_rec/w_l_rec/w_ua_rec"),
    ("rec_release_s", math.nan, "rec_release_s"),
])
def test_bad_setting_names_its_field(prec: str, gain: str, value: float, field: str) -> None:
    """bc_ctrl_cfg_validate through the binding: the error names the setting."""
    c = core.Controller(prec)
    assert c.cfg_error() == "none"
    with pytest.raises(ValueError, match=f"setting '{field}' out of range"):
        c.set(gain, value)
    assert c.cfg_error() == field
    # the refused configuration leaves the controller in INIT: zero torque, input rejected
    o = c.unpack(c.step(1, 1000, core.stance(0.9, prec), np.zeros(3)))
    assert o["mode"] == 0 and core.REJECTS[o["reject"]] == "unconfigured", o
    assert np.all(o["tau"] == 0.0) and o["faults"] == 0, o
    assert c.rejects()["unconfigured"] == 1


def test_wraparound_is_not_a_fault() -> None:
    """seq and t_us are uint32 and wrap: crossing 2^32 is a normal advance."""
    f = Feed("double")
    f.seq, f.t = 2**32 - 3, 2**32 - 2500
    for _ in range(6):
        o = f.good()
        f.seq &= 0xFFFFFFFF
        f.t &= 0xFFFFFFFF
    assert o["mode"] == MODE_BALANCE and o["faults"] == 0, o


# ------------------------------------------------------------------ the object checker

SNIPPETS = {
    "clean": "double ok_fn(double x) { return x * 2.0; }\n",
    "heap": "#include <stdlib.h>\nvoid *bad_heap(unsigned n) { return malloc(n); }\n",
    "stdio": "#include <stdio.h>\nvoid bad_print(int x) { printf(\"%d\\n\", x); }\n",
    "exit": "#include <stdlib.h>\nvoid bad_exit(int x) { if (x) abort(); exit(1); }\n",
    # Two calls on halves: not a tail call, so -O2 cannot turn it into a loop.
    "recursion": ("int tree_sum(const int *a, int n) {\n"
                  "    if (n <= 1) return n ? a[0] : 0;\n"
                  "    return tree_sum(a, n / 2) * 3 + tree_sum(a + n / 2, n - n / 2);\n}\n"),
    "vla": ("double vla_sum(int n, const double *x) {\n"
            "    double buf[n]; double s = 0; int i;\n"
            "    for (i = 0; i < n; i++) buf[i] = x[i] * x[i];\n"
            "    for (i = 0; i < n; i++) s += buf[i] / (1.0 + buf[(i * 7) % n]);\n"
            "    return s;\n}\n"),
}
# Mutual recursion across two objects: only the merged call graph shows the cycle.
MUTUAL = {
    "ping.c": "int pong(int n);\nint ping(int n) { return n <= 0 ? 0 : 1 + 2 * pong(n - 1); }\n",
    "pong.c": "int ping(int n);\nint pong(int n) { return n <= 0 ? 1 : 3 * ping(n - 2) - 1; }\n",
}


def build(tmp: Path, files: dict[str, str]) -> Path:
    gcc = shutil.which("gcc")
    assert gcc, "gcc is needed for the checker tests"
    src = tmp / "src"
    obj = tmp / "obj"
    src.mkdir()
    obj.mkdir()
    for name, text in files.items():
        (src / name).write_text(text)
        # as the Makefile's per-object build, from the source root
        subprocess.run([gcc, "-std=c99", "-O2", "-c", "-fstack-usage", "-fcallgraph-info=su",
                        name, "-o", str(obj / (Path(name).stem + ".o"))],
                       cwd=src, check=True, capture_output=True)
    return obj


def run_checker(tmp: Path, files: dict[str, str], capsys) -> tuple[int, str]:
    obj = build(tmp, files)
    rc = cco.main([str(obj), "--src-root", str(tmp / "src")])
    return rc, capsys.readouterr().out


def test_checker_passes_clean_object(tmp_path: Path, capsys) -> None:
    rc, out = run_checker(tmp_path, {"clean.c": SNIPPETS["clean"]}, capsys)
    assert rc == 0, out


@pytest.mark.parametrize("kind,needle", [
    ("heap", "forbidden heap symbol 'malloc'"),
    ("stdio", "forbidden stdio symbol"),
    ("exit", "forbidden exit symbol"),
    ("recursion", "self-recursion: tree_sum"),
    ("vla", "VLA"),
])
def test_checker_fails_bad_object(kind: str, needle: str, tmp_path: Path, capsys) -> None:
    files = {"clean.c": SNIPPETS["clean"], f"{kind}.c": SNIPPETS[kind]}
    rc, out = run_checker(tmp_path, files, capsys)
    assert rc == 1, out
    assert needle in out, out


def test_checker_finds_cross_object_recursion(tmp_path: Path, capsys) -> None:
    rc, out = run_checker(tmp_path, MUTUAL, capsys)
    assert rc == 1, out
    assert "mutual recursion: ping -> pong" in out, out


def test_checker_vla_by_stack_usage_alone(tmp_path: Path, capsys) -> None:
    """Without the recompile, the .su 'dynamic' frame alone catches the VLA."""
    obj = build(tmp_path, {"vla.c": SNIPPETS["vla"]})
    rc = cco.main([str(obj), "--no-compile"])
    out = capsys.readouterr().out
    assert rc == 1 and "unbounded dynamic stack" in out, out


def test_checker_passes_the_core() -> None:
    """The real core objects (make core) pass, and the report has the stack depth."""
    dirs = [REPO / "build" / "obj" / p for p in PRECISIONS]
    missing = [str(d) for d in dirs if not (d / ".done").exists()]
    assert not missing, f"per-object core build missing ({missing}): run `make core`"
    r = subprocess.run([sys.executable, str(REPO / "tools" / "check_core_objects.py"),
                        *map(str, dirs)], capture_output=True, text=True)
    assert r.returncode == 0, r.stdout + r.stderr
    assert r.stdout.count("worst static stack depth of bc_ctrl_step") == 2, r.stdout


# ------------------------------------------------------------------ found by tests/fuzz

@pytest.mark.parametrize("prec", PRECISIONS)
def test_first_tick_at_odd_pose_does_not_crash(prec: str) -> None:
    """An in-range input (shank horizontal, knee 1.5637 rad, hip 0, at rest), the first
    tick after init. Found by tests/fuzz: bc_qp_solve added a 4th row to a full active
    set (n = 3), writing qp->active[3] out of bounds, and the double build segfaulted.
    Run in a child process, since that failure is a crash."""
    code = ("from sim_bridge import core\n"
            f"c = core.Controller({prec!r})\n"
            "o = c.unpack(c.step(1, 1000, [0.0, 1.5636546090503896, 0.0], [0.0, 0.0, 0.0]))\n"
            "assert o['mode'] == 3 and o['faults'] & 0x20, o\n"
            "r = core.idqp([0.0, 1.5636546090503896, 0.0], [0.0, 0.0, 0.0], "
            f"precision={prec!r})\n"
            "print('ok', o['tau'], r['flags'])\n")
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                       cwd=REPO, timeout=60)
    assert r.returncode == 0, f"child exited {r.returncode}: {r.stderr[-500:]}"
