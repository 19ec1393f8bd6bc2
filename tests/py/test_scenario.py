"""Scenario files: every committed one loads; malformed ones are refused by name."""
from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from sim_bridge.plant import NOMINAL_Q
from sim_bridge.scenario import ScenarioError, load, loads
from sim_bridge.transport import ControllerSettings

SCEN = Path(__file__).resolve().parents[1] / "scenarios"
FILES = sorted(SCEN.glob("*.toml"))


def test_all_files_present() -> None:
    names = {p.stem for p in FILES}
    assert {"rist", "rist_wide", "hvt", "edt", "push", "mismatch"} <= names


@pytest.mark.parametrize("path", FILES, ids=[p.stem for p in FILES])
def test_file_loads(path: Path) -> None:
    s = load(path)
    assert s.kind in ("rist", "hvt", "edt", "push")
    assert isinstance(s.controller, ControllerSettings)
    r = s.draw(0)
    assert r.q0.shape == (3,) and r.qd0.shape == (3,)
    assert np.all(np.abs(r.q0 - NOMINAL_Q) <= np.array(s.perturbation.q_rad) + 1e-15)


def test_contents() -> None:
    rist = load(SCEN / "rist.toml")
    assert (rist.kind, rist.duration_s, rist.runs) == ("rist", 10.0, 200)
    assert rist.perturbation.q_rad == (0.1,) * 3 and rist.perturbation.qd_rad_s == (0.1,) * 3
    wide = load(SCEN / "rist_wide.toml")
    assert wide.perturbation.q_rad == (0.3,) * 3 and wide.perturbation.qd_rad_s == (0.5,) * 3
    hvt = load(SCEN / "hvt.toml")
    assert hvt.reference.height == ((0.0, 0.9), (5.0, 0.8), (20.0, 1.0))
    assert hvt.duration_s == 30.0
    assert [hvt.reference.h_at(t) for t in (0, 4.999, 5.0, 19.9, 20.0, 29)] == \
        [0.9, 0.9, 0.8, 0.8, 1.0, 1.0]
    edt = load(SCEN / "edt.toml")
    (p,) = edt.pushes
    assert (p.t_s, p.force_n, p.duration_s, p.body) == (20.0, 0.1, 0.01, "torso")
    assert math.isclose(p.impulse_ns, 1e-3)
    push = load(SCEN / "push.toml")
    assert push.pushes[0].duration_s == 0.02 and push.pushes[0].direction == 1
    mm = load(SCEN / "mismatch.toml")
    assert mm.plant.randomize and mm.plant.encoder == "mit"
    assert mm.plant.actuation_delay_ms == 2
    draws = [mm.draw(i).plant for i in range(50)]
    ms = np.array([d.mass_scale for d in draws])
    ls = np.array([d.length_scale for d in draws])
    assert ms.min() >= 0.8 and ms.max() <= 1.2 and ls.min() >= 0.9 and ls.max() <= 1.1
    assert ms.std() > 0.05                                  # really drawn per run
    assert all(d.encoder == "mit" and d.actuation_delay_ms == 2 for d in draws)


def test_draws_deterministic() -> None:
    s = load(SCEN / "rist.toml")
    a, b, c = s.draw(3), s.draw(3), s.draw(4)
    np.testing.assert_array_equal(a.q0, b.q0)
    np.testing.assert_array_equal(a.qd0, b.qd0)
    assert not np.array_equal(a.q0, c.q0)


BASE = 'kind = "rist"\nduration_s = 10.0\n'


@pytest.mark.parametrize("text,needles", [
    ('kind = "rist"\nduration_s = "ten"\n', ["duration_s", "number", "str"]),
    (BASE + "runs = 2.5\n", ["runs", "integer"]),
    (BASE + "runs = true\n", ["runs", "integer"]),
    (BASE + "colour = 3\n", ["unknown key 'colour'", "top level"]),
    (BASE + "[plant]\nmass_scal = 1.0\n", ["unknown key 'mass_scal'", "[plant]"]),
    (BASE + "[controller]\nsolver = 'sqp'\n", ["solver", "[controller]", "newton"]),
    (BASE + "[controller]\nhorizon = 40\n", ["horizon", "[controller]", "<= 20"]),
    (BASE + "[reference]\nheight = [[0.0, 0.9], [5.0, 0.8], [4.0, 1.0]]\n",
     ["height", "[reference]", "strictly increasing", "entry 2"]),
    (BASE + "[reference]\nheight = [[0.0, 0.9], [5.0, 0.8], [5.0, 1.0]]\n",
     ["strictly increasing"]),
    (BASE + "[reference]\nheight = [[0.0, 0.9], [5.0, 3.0]]\n", ["height[1] h_m", "<="]),
    (BASE + "[reference]\nheight = [[1.0, 0.9]]\n", ["start at t_s = 0"]),
    (BASE + "[reference]\nheight = [[0.0, 0.9], [12.0, 0.8]]\n", ["duration_s"]),
    (BASE + "[reference]\nheight = [[0.0, 0.9, 1]]\n", ["[t_s, h_m]"]),
    (BASE + "[perturbation]\nq_rad = [0.1, 0.1]\n", ["q_rad", "[perturbation]", "3"]),
    (BASE + "[perturbation]\nq_rad = -0.1\n", ["q_rad", ">= 0"]),
    (BASE + "[plant]\nencoder = 'can'\n", ["encoder", "'mit'"]),
    (BASE + "[plant]\nactuation_delay_ms = 1.5\n", ["actuation_delay_ms", "whole"]),
    (BASE + "[plant]\nrandomize = 1\n", ["randomize", "true or false"]),
    (BASE + "[plant]\nrandomize = true\nmass_scale = [1.2, 0.8]\n", ["lo > hi"]),
    (BASE + "[[push]]\nt_s = 1.0\nforce_n = 10.0\nduration_s = 0.02\ndirection = 2\n",
     ["direction", "push #1"]),
    (BASE + "[[push]]\nt_s = 1.0\nforce_n = 10.0\n", ["missing key 'duration_s'", "push #1"]),
    (BASE + "[[push]]\nt_s = 1.0\nforce_n = 10.0\nduration_s = 0.02\nbody = 'head'\n",
     ["body", "'torso'"]),
    (BASE + "[[push]]\nt_s = 9.99\nforce_n = 10.0\nduration_s = 0.02\n", ["after duration_s"]),
    (BASE + "[[push]]\nt_s = 1.0\nforce_n = 1.0\nduration_s = 0.1\nwhen = 1\n",
     ["unknown key 'when'", "push #1"]),
    ('kind = "edt"\nduration_s = 10.0\n', ["needs at least one [[push]]"]),
    ('kind = "walk"\nduration_s = 10.0\n', ["kind", "'rist'"]),
    ('duration_s = 10.0\n', ["missing required key 'kind'"]),
    ("kind = 'rist'\nduration_s = \n", ["not valid TOML"]),
    (BASE + "plant = 3\n", ["'plant' must be a table"]),
])
def test_malformed_refused(text: str, needles: list[str]) -> None:
    with pytest.raises(ScenarioError) as e:
        loads(text, source="bad.toml")
    msg = str(e.value)
    assert msg.startswith("bad.toml: ")
    for n in needles:
        assert n in msg, f"{n!r} not in {msg!r}"
    assert isinstance(e.value, ValueError)


def test_optional_forms() -> None:
    s = loads(BASE + "[perturbation]\nq_rad = [0.1, 0.2, 0.3]\n[plant]\nmass_scale = 1.1\n"
              "[controller]\nsolver = 'ngd'\nhorizon = 10\nprecision = 'float'\n"
              "[[push]]\nt_s = 1.0\nforce_n = 5\nduration_s = 0.02\ndirection = '-x'\n")
    assert s.perturbation.q_rad == (0.1, 0.2, 0.3)
    assert s.plant.mass_scale == (1.1, 1.1, 1.1)
    assert s.controller == ControllerSettings(solver="ngd", horizon=10, precision="float")
    assert s.pushes[0].direction == -1 and s.pushes[0].spec().force_n == -5.0
    r = loads(BASE + "[plant]\nrandomize = true\nmass_scale = [[0.9, 1.1], [1, 1], [0.5, 2]]\n")
    assert r.plant.mass_scale == ((0.9, 1.1), (1.0, 1.0), (0.5, 2.0))
    assert r.draw(0).plant.mass_scale[1] == 1.0


@pytest.mark.parametrize("precision", ["double", "float"])
def test_height_outside_firmware_range_refused(precision: str) -> None:
    # The core rejects a reference outside bc_ctrl_cfg_t's h_ref_min..h_ref_max as invalid
    # input (held; a run of them latches a fault); the bench refuses such a scenario with
    # the core's own limits, read through the binding.
    from sim_bridge import core
    lo, hi = core.h_ref_limits(precision)
    assert 0.5 < lo < 0.9 < hi <= 1.05
    c = core.Controller(precision=precision)
    assert c.unpack(c.step(1, 1000, NOMINAL_Q, np.zeros(3), h_ref=lo))["reject"] == 0
    c = core.Controller(precision=precision)
    assert core.REJECTS[c.unpack(c.step(1, 1000, NOMINAL_Q, np.zeros(3),
                                        h_ref=lo - 0.01))["reject"]] == "range"
    ctl = f"[controller]\nprecision = '{precision}'\n"
    for h, name in ((lo - 0.01, "h_ref_min"), (min(hi + 0.01, 1.05), "h_ref_max")):
        if name == "h_ref_max" and hi >= 1.05:
            continue            # nothing the scenario's own range lets through
        with pytest.raises(ScenarioError) as e:
            loads(BASE + f"[reference]\nheight = [[0.0, 0.9], [5.0, {h!r}]]\n" + ctl,
                  source="low.toml")
        msg = str(e.value)
        assert name in msg and f"{lo if name == 'h_ref_min' else hi:.6g}" in msg, msg
        assert "firmware" in msg and "height[1]" in msg, msg
    s = loads(BASE + f"[reference]\nheight = [[0.0, 0.9], [5.0, {lo!r}]]\n" + ctl)
    assert s.reference.height[1][1] == lo
