"""The ctypes binding's bc_output_t (sim_bridge.core.output_type): a ctypes.Structure built
from the library's own table of the struct (offsetof/sizeof in bc_shim.c) and checked
against its size and offsets; every member of bc_ctrl.h's bc_output_t is in the table;
a table that misses one fails loudly."""
from __future__ import annotations

import ctypes as C
import re
from pathlib import Path

import numpy as np
import pytest

from sim_bridge import core
from sim_bridge.plant import NOMINAL_Q

REPO = Path(__file__).resolve().parents[2]


def _header_members() -> list[str]:
    """Member names of bc_output_t, in order, from firmware/core/bc_ctrl.h."""
    text = (REPO / "firmware" / "core" / "bc_ctrl.h").read_text()
    body = re.search(r"typedef struct \{((?:(?!typedef struct).)*?)\} bc_output_t;", text,
                     re.S)
    assert body, "bc_output_t not found in bc_ctrl.h"
    code = re.sub(r"/\*.*?\*/", "", body.group(1), flags=re.S)
    names = []
    for decl in code.split(";"):
        decl = decl.strip()
        if decl:
            names += [re.match(r"\s*\**\s*(\w+)", d.split("[")[0].split()[-1]).group(1)
                      for d in decl.split(",")]
    return names


@pytest.mark.parametrize("precision", ["double", "float"])
def test_output_struct_matches_c(precision: str) -> None:
    lib = core.load(precision)
    table = core.c_output_fields(lib)
    assert [n for n, *_ in table] == _header_members()
    t = core.output_type(precision)
    assert C.sizeof(t) == lib.bc_shim_output_size()
    real = C.c_float if precision == "float" else C.c_double
    assert t.tau.size == 3 * C.sizeof(real) and t.mode.size == C.sizeof(C.c_int)
    for name, _, off, size in table:
        assert (getattr(t, name).offset, getattr(t, name).size) == (off, size), name
    c = core.Controller(precision)
    o = c.step(1, 1000, NOMINAL_Q, np.zeros(3))
    assert isinstance(o, t)
    d = c.unpack(o)
    assert set(d) == {n for n, *_ in table}
    assert d["mode"] == 2 and d["reject"] == 0 and d["mpc_solved"] is True
    assert np.all(np.isfinite(d["tau"])) and d["tau"].shape == (3,)
    assert abs(d["com"][1] - 0.9) < 1e-3 and d["grf"][1] > 0


def test_table_missing_a_field_fails_loudly() -> None:
    lib = core.load("double")
    table = core.c_output_fields(lib)
    size = lib.bc_shim_output_size()
    core.output_struct(table, size, C.c_double)                    # the real one passes
    mid = [f for f in table if f[0] != "mpc_grad_norm"]            # shifts later offsets
    with pytest.raises(core.LayoutMismatch, match="offset"):
        core.output_struct(mid, size, C.c_double)
    with pytest.raises(core.LayoutMismatch, match="sizeof"):
        core.output_struct(table[:-1], size, C.c_double)           # a field at the end
    with pytest.raises(core.LayoutMismatch):
        core.output_struct(table, size, C.c_float)                 # the wrong real_t
