"""ctypes binding to the firmware core's host shared library (build/host/<prec>/libbc.so).

One binding serves both precisions: the shim converts doubles to the build's real_t.
Build the libraries with `make core`.
"""
from __future__ import annotations

import ctypes as C
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
_D = C.POINTER(C.c_double)

MODES = {0: "INIT", 1: "STANDBY", 2: "BALANCE", 3: "FAULT"}
REJECTS = {0: "accepted", 1: "nonfinite", 2: "range", 3: "seq", 4: "stale", 5: "unconfigured"}
FAULT_BITS = {0x01: "input", 0x02: "seq", 0x04: "stale", 0x08: "watchdog", 0x10: "solver",
              0x20: "joint", 0x40: "saturated", 0x80: "falling"}
SOLVERS = {"newton": 0, "ngd": 1}


def _ptr(a: np.ndarray):
    return a.ctypes.data_as(_D)


def lib_path(precision: str = "double") -> Path:
    if precision not in ("float", "double"):
        raise ValueError(f"precision must be 'float' or 'double', not {precision!r}")
    return ROOT / "build" / "host" / precision / "libbc.so"


@lru_cache(maxsize=None)
def load(precision: str = "double") -> C.CDLL:
    path = lib_path(precision)
    if not path.exists():
        raise FileNotFoundError(f"{path} is missing: run `make core` first")
    lib = C.CDLL(str(path))
    lib.bc_shim_sizeof.restype = C.c_int
    lib.bc_shim_init.argtypes = [C.c_void_p] + [C.c_int] * 6
    lib.bc_shim_step.argtypes = [C.c_void_p, C.c_int, C.c_uint, C.c_uint, _D, _D, C.c_double,
                                 C.c_double, C.c_int, C.c_void_p]
    lib.bc_shim_real_is_float.restype = C.c_int
    lib.bc_shim_output_size.restype = C.c_int
    lib.bc_shim_output_nfields.restype = C.c_int
    lib.bc_shim_output_field.argtypes = [C.c_int] + [C.POINTER(C.c_int)] * 3
    lib.bc_shim_output_field.restype = C.c_char_p
    lib.bc_shim_set.argtypes = [C.c_void_p, C.c_char_p, C.c_double]
    lib.bc_shim_cfg_error.argtypes = [C.c_void_p]
    lib.bc_shim_cfg_error.restype = C.c_char_p
    lib.bc_shim_rejects.argtypes = [C.c_void_p, C.c_int]
    lib.bc_shim_rejects.restype = C.c_uint
    lib.bc_shim_reset.argtypes = [C.c_void_p]
    lib.bc_shim_h_ref_limits.argtypes = [_D, _D]
    lib.bc_shim_model_eval.argtypes = [_D, _D, _D]
    lib.bc_shim_stance.argtypes = [C.c_double, _D]
    lib.bc_shim_mpc_setup.argtypes = [C.c_int, C.c_int, C.c_int, C.c_int, C.c_double]
    lib.bc_shim_mpc_prob.argtypes = [_D]
    lib.bc_shim_mpc_solve.argtypes = [_D, _D, C.c_int, C.c_int, _D, _D]
    lib.bc_shim_mpc_cost.argtypes = [_D, _D, _D]
    lib.bc_shim_mpc_cost.restype = C.c_double
    lib.bc_shim_qp_solve.argtypes = [C.c_int, C.c_int, _D, _D, _D, _D, C.c_int, _D, _D,
                                     C.POINTER(C.c_int)]
    lib.bc_shim_idqp.argtypes = [_D, _D, _D, _D, _D, _D, _D, C.POINTER(C.c_int), _D, _D,
                                 C.POINTER(C.c_int)]
    return lib


class LayoutMismatch(RuntimeError):
    """The library's bc_output_t table disagrees with the struct's real layout."""


def c_output_fields(lib: C.CDLL) -> list[tuple[str, str, int, int]]:
    """The library's table of bc_output_t (firmware/hal/host/bc_shim.c, from offsetof and
    sizeof): (name, kind 'r' real_t / 'i' int / 'u' unsigned, offset, size) in bytes."""
    out = []
    for i in range(lib.bc_shim_output_nfields()):
        kind, off, size = C.c_int(), C.c_int(), C.c_int()
        name = lib.bc_shim_output_field(i, C.byref(kind), C.byref(off), C.byref(size))
        out.append((name.decode(), chr(kind.value), off.value, size.value))
    return out


def output_struct(fields: list[tuple[str, str, int, int]], size: int, real: type,
                  name: str = "bc_output_t") -> type:
    """A ctypes.Structure from the table, checked against the C struct: sizeof equal and
    every field at its C offset, else LayoutMismatch naming each difference (a field of
    the struct missing from the table shifts the offsets or the size)."""
    elem = {"r": real, "i": C.c_int, "u": C.c_uint}
    cfields = []
    for n, kind, _, sz in fields:
        t = elem[kind]
        count, rest = divmod(sz, C.sizeof(t))
        if rest or count < 1:
            raise LayoutMismatch(f"{name}.{n}: {sz} bytes is not a whole number of {t}")
        cfields.append((n, t * count if count > 1 else t))
    struct = type(name, (C.Structure,), {"_fields_": cfields})
    bad = [f"{n}: offset {getattr(struct, n).offset} here, {off} in C"
           for n, _, off, _ in fields if getattr(struct, n).offset != off]
    if C.sizeof(struct) != size:
        bad.append(f"sizeof {C.sizeof(struct)} from the table, {size} in C")
    if bad:
        raise LayoutMismatch(f"{name} of the binding differs from the library's: "
                             + "; ".join(bad) + " (is every field of bc_ctrl.h's "
                             "bc_output_t in bc_shim.c's g_out_fields?)")
    return struct


@lru_cache(maxsize=None)
def output_type(precision: str = "double") -> type:
    """bc_output_t of a build as a ctypes.Structure (checked: output_struct)."""
    lib = load(precision)
    real = C.c_float if lib.bc_shim_real_is_float() else C.c_double
    return output_struct(c_output_fields(lib), lib.bc_shim_output_size(), real,
                         f"bc_output_t_{precision}")


@dataclass
class Kin:
    com: np.ndarray
    comd: np.ndarray
    jc: np.ndarray       # (2, 3)
    jcdqd: np.ndarray
    D: np.ndarray        # (3, 3)
    H: np.ndarray
    lc: float
    al: np.ndarray
    aldqd: float
    l_ankle: float
    pc: np.ndarray       # (3, 2)
    th: np.ndarray


def model_eval(q, qd, precision: str = "double") -> Kin:
    lib = load(precision)
    q = np.ascontiguousarray(q, float)
    qd = np.ascontiguousarray(qd, float)
    o = np.zeros(64)
    lib.bc_shim_model_eval(_ptr(q), _ptr(qd), _ptr(o))
    return Kin(o[0:2].copy(), o[2:4].copy(), o[4:10].reshape(2, 3).copy(), o[10:12].copy(),
               o[12:21].reshape(3, 3).copy(), o[21:24].copy(), float(o[24]), o[25:28].copy(),
               float(o[28]), float(o[29]), o[30:36].reshape(3, 2).copy(), o[36:39].copy())


def h_ref_limits(precision: str = "double") -> tuple[float, float]:
    """(h_ref_min, h_ref_max) in m: the COM-height references the core accepts (its
    default configuration); a sample outside is rejected as out of range."""
    lo, hi = C.c_double(), C.c_double()
    load(precision).bc_shim_h_ref_limits(C.byref(lo), C.byref(hi))
    return lo.value, hi.value


def stance(h: float = 0.9, precision: str = "double") -> np.ndarray:
    q = np.zeros(3)
    err = load(precision).bc_shim_stance(h, _ptr(q))
    if err != 0:
        raise ValueError(f"no stance for height {h}")
    return q


class Mpc:
    """The core's MPC alone (one global problem per loaded library)."""

    def __init__(self, horizon=20, solver="newton", cp_form="dcm", disc="zoh", z=0.9,
                 precision="double"):
        self.lib = load(precision)
        self.P = horizon
        err = self.lib.bc_shim_mpc_setup(SOLVERS[solver], horizon, {"dcm": 0, "seed": 1}[cp_form],
                                         {"zoh": 0, "euler": 1}[disc], z)
        if err != 0:
            raise ValueError(f"MPC setup failed ({err})")
        p = np.zeros(13)
        self.lib.bc_shim_mpc_prob(_ptr(p))
        self.zeta, self.vmax, self.c = p[0], p[1:3].copy(), p[3:5].copy()
        self.Ad, self.Bd = p[5:9].reshape(2, 2).copy(), p[9:13].reshape(2, 2).copy()

    def solve(self, s0, v_prev=(0.0, 0.0), V0=None, max_iter=30):
        s0 = np.ascontiguousarray(s0, float)
        vp = np.ascontiguousarray(v_prev, float)
        V = np.zeros(2 * self.P) if V0 is None else np.ascontiguousarray(V0, float).copy()
        info = np.zeros(5)
        self.lib.bc_shim_mpc_solve(_ptr(s0), _ptr(vp), int(V0 is not None), max_iter, _ptr(V),
                                   _ptr(info))
        return V, dict(code=int(info[0]), iters=int(info[1]), cost=float(info[2]),
                       grad_norm=float(info[3]), flags=int(info[4]))

    def cost(self, s0, v_prev, V) -> float:
        s0 = np.ascontiguousarray(s0, float)
        vp = np.ascontiguousarray(v_prev, float)
        V = np.ascontiguousarray(V, float)
        return float(self.lib.bc_shim_mpc_cost(_ptr(s0), _ptr(vp), _ptr(V)))


def qp_solve(G, g, Cm, d, max_iter=40, precision="double"):
    """min 1/2 x'Gx + g'x s.t. C x >= d with the core's dense QP solver."""
    lib = load(precision)
    G = np.ascontiguousarray(G, float); g = np.ascontiguousarray(g, float)
    Cm = np.ascontiguousarray(Cm, float); d = np.ascontiguousarray(d, float)
    n, m = len(g), len(d)
    x, lam, it = np.zeros(n), np.zeros(max(m, 1)), C.c_int(0)
    err = lib.bc_shim_qp_solve(n, m, _ptr(G), _ptr(g), _ptr(Cm), _ptr(d), max_iter, _ptr(x),
                               _ptr(lam), C.byref(it))
    return err, x, lam[:m], it.value


def idqp(q, qd, h_ref=0.9, th_ref=np.pi / 2, lc_ref=0.0, lc_rate=0.0, ua_ref=0.0,
         u_prev=(0.0, 0.0, 0.0), precision="double"):
    """One ID-QP at a state; returns the QP it solved and its solution."""
    lib = load(precision)
    q = np.ascontiguousarray(q, float); qd = np.ascontiguousarray(qd, float)
    refs = np.array([h_ref, th_ref, lc_ref, lc_rate, ua_ref, *u_prev], float)
    G, g, Cm, d = np.zeros(9), np.zeros(3), np.zeros(60), np.zeros(20)
    tau, qdd = np.zeros(3), np.zeros(3)
    m, flags = C.c_int(0), C.c_int(0)
    err = lib.bc_shim_idqp(_ptr(q), _ptr(qd), _ptr(refs), _ptr(G), _ptr(g), _ptr(Cm), _ptr(d),
                           C.byref(m), _ptr(tau), _ptr(qdd), C.byref(flags))
    mm = m.value
    return dict(err=err, G=G.reshape(3, 3), g=g, C=Cm[:3 * mm].reshape(mm, 3), d=d[:mm],
                tau=tau, qdd=qdd, flags=flags.value)


class Controller:
    """One controller instance (bc_ctrl_t) in caller-owned memory."""

    STEP, FAST, MPC, NO_INPUT = 0, 1, 2, 3

    def __init__(self, precision="double", solver="newton", horizon=20, mpc_period_ticks=1,
                 mpc_iters_tick=0, cp_form="dcm", disc="zoh"):
        self.lib = load(precision)
        self.mem = C.create_string_buffer(self.lib.bc_shim_sizeof())
        if solver not in SOLVERS:
            raise ValueError(f"solver must be one of {sorted(SOLVERS)}, not {solver!r}")
        err = self.lib.bc_shim_init(self.mem, SOLVERS[solver], horizon, mpc_period_ticks,
                                    mpc_iters_tick, {"dcm": 0, "seed": 1}[cp_form],
                                    {"zoh": 0, "euler": 1}[disc])
        if err != 0:
            raise ValueError(f"controller init failed with error {err}: "
                             f"setting {self.cfg_error()!r} out of range")
        self._out = output_type(precision)()
        self._q = np.zeros(3)
        self._qd = np.zeros(3)

    def step(self, seq, t_us, q, qd, h_ref=0.9, th_ref=np.pi / 2, enable=True, mode=0):
        """One tick; returns this controller's bc_output_t (a ctypes.Structure, rewritten
        by the next step: `unpack` copies it)."""
        self._q[:] = q
        self._qd[:] = qd
        self.lib.bc_shim_step(self.mem, mode, seq & 0xFFFFFFFF, t_us & 0xFFFFFFFF,
                              _ptr(self._q), _ptr(self._qd), h_ref, th_ref, int(enable),
                              C.byref(self._out))
        return self._out

    @staticmethod
    def unpack(o: C.Structure) -> dict:
        """A bc_output_t as a dict of its fields: arrays as numpy copies, mpc_solved bool."""
        d = {}
        for name, _ in o._fields_:
            v = getattr(o, name)
            d[name] = np.array(v[:], float) if isinstance(v, C.Array) else v
        d["mpc_solved"] = bool(d["mpc_solved"])
        return d

    def rejects(self) -> dict:
        return {name: int(self.lib.bc_shim_rejects(self.mem, i)) for i, name in REJECTS.items()
                if i}

    def reset(self):
        self.lib.bc_shim_reset(self.mem)

    def cfg_error(self) -> str:
        """The setting that failed validation at the last init ("none" when it passed)."""
        return self.lib.bc_shim_cfg_error(self.mem).decode()

    def set(self, name: str, value: float) -> None:
        """Set a named gain and re-initialise (tuning experiments)."""
        err = self.lib.bc_shim_set(self.mem, name.encode(), float(value))
        if err == -1:
            raise ValueError(f"unknown gain {name!r}")
        if err != 0:
            raise ValueError(f"invalid gain {name!r} = {value}: setting "
                             f"{self.cfg_error()!r} out of range (error {err})")
