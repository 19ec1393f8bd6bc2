"""Wire formats of SPEC §7: the CAN DBC and its shared vectors, and the LCM types.

CAN: cantools (the Python packer) against the committed vectors and an independent
bit-level reference of Ben Katz's layout; DLC and special-frame rules; the property that no
clamped command can equal a special frame. LCM: the lcm-gen C and Python code agree on
fingerprints and bytes, against an independent fingerprint and struct layout.
"""
from __future__ import annotations

import importlib
import importlib.util
import itertools
import json
import math
import random
import re
import struct
import subprocess
import sys
from fractions import Fraction
from pathlib import Path
from types import ModuleType
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]

# SPEC §7 ranges (independent of the DBC): name -> (min, max, bits).
MIT_CMD = {"p_des": (-12.5, 12.5, 16), "v_des": (-65.0, 65.0, 12), "kp": (0.0, 500.0, 12),
           "kd": (0.0, 5.0, 12), "t_ff": (-250.0, 250.0, 12)}
MIT_REPLY = {"p": (-12.5, 12.5, 16), "v": (-65.0, 65.0, 12), "t": (-250.0, 250.0, 12)}
REF = {"h_ref": (0.0, 1.5, 16), "torso_ref": (0.0, math.pi, 16)}
SPECIALS = {bytes.fromhex("fffffffffffffffc"), bytes.fromhex("fffffffffffffffd"),
            bytes.fromhex("fffffffffffffffe")}


# ---------------------------------------------------------------- fixtures
@pytest.fixture(scope="module")
def gen() -> ModuleType:
    spec = importlib.util.spec_from_file_location("gen_can_vectors",
                                                  ROOT / "tools" / "gen_can_vectors.py")
    assert spec and spec.loader
    mod = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = mod  # dataclasses look their module up there
    spec.loader.exec_module(mod)
    return mod


@pytest.fixture(scope="module")
def db(gen: ModuleType) -> Any:
    return gen.load_db()


@pytest.fixture(scope="module")
def vectors() -> dict[str, Any]:
    return json.loads((ROOT / "tests" / "vectors" / "can_vectors.json").read_text())


def round_half_even(y: Fraction) -> int:
    f = math.floor(y)
    d = y - f
    return f + 1 if d > Fraction(1, 2) or (d == Fraction(1, 2) and f % 2 == 1) else f


def ref_count(x: float, lo: float, hi: float, bits: int, max_count: int | None = None) -> int:
    """SPEC quantiser in exact arithmetic: clamp, (x-min)(2^bits-1)/(max-min), round."""
    n = 2**bits - 1
    x = min(max(x, lo), hi)
    c = round_half_even((Fraction(x) - Fraction(lo)) * n / (Fraction(hi) - Fraction(lo)))
    return min(c, n if max_count is None else max_count)


def katz_pack_cmd(p: int, v: int, kp: int, kd: int, t: int) -> bytes:
    """Ben Katz's pack_cmd byte layout, written out independently of the DBC."""
    return bytes([p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (kp >> 8), kp & 0xFF,
                  kd >> 4, ((kd & 0xF) << 4) | (t >> 8), t & 0xFF])


def katz_pack_reply(motor: int, p: int, v: int, t: int) -> bytes:
    return bytes([motor, p >> 8, p & 0xFF, v >> 4, ((v & 0xF) << 4) | (t >> 8), t & 0xFF])


# ---------------------------------------------------------------- CAN: DBC and vectors
def test_vectors_are_current(gen: ModuleType) -> None:
    """The committed JSON and C header equal a fresh generation from the DBC."""
    for path, text in gen.outputs().items():
        assert path.read_text() == text, f"{path.name} is stale: run tools/gen_can_vectors.py"


def test_dbc_bus_and_ids(db: Any) -> None:
    assert db.buses[0].baudrate == 1_000_000
    ids = {m.name: m.frame_id for m in db.messages}
    assert ids == {"MIT_CMD_1": 1, "MIT_CMD_2": 2, "MIT_CMD_3": 3, "MIT_REPLY_1": 0x11,
                   "MIT_REPLY_2": 0x12, "MIT_REPLY_3": 0x13, "REF": 0x20, "STATUS": 0x21}
    for m in db.messages:
        assert not m.is_extended_frame and m.frame_id < 0x800 and not m.is_fd
        assert m.length == (6 if m.name.startswith("MIT_REPLY") else 8)
        assert all(s.byte_order == "big_endian" for s in m.signals)


@pytest.mark.parametrize("kind,fields", [("MIT_CMD", MIT_CMD), ("MIT_REPLY", MIT_REPLY)])
def test_dbc_scaling_is_spec_scaling(db: Any, kind: str, fields: dict) -> None:
    """scale = (max-min)/(2^bits-1) exactly (same double as C computes), offset = min, and
    the p_des maximum is count 0xFFFE (count 0xFFFF is left to the special frames)."""
    for m in (1, 2, 3):
        msg = db.get_message_by_name(f"{kind}_{m}")
        for name, (lo, hi, bits) in fields.items():
            s = msg.get_signal_by_name(name)
            assert s.length == bits and not s.is_signed
            assert s.scale == (hi - lo) / (2**bits - 1)
            assert s.offset == lo and s.minimum == lo
            top = lo + 0xFFFE * s.scale if name == "p_des" else hi
            assert s.maximum == top


def test_ref_status_layout(db: Any) -> None:
    ref = db.get_message_by_name("REF")
    for name, (lo, hi, bits) in REF.items():
        s = ref.get_signal_by_name(name)
        assert (s.length, s.scale, s.offset, s.minimum, s.maximum) == \
            (bits, (hi - lo) / (2**bits - 1), lo, lo, hi)
    data = ref.encode({"h_ref": 0.9, "torso_ref": math.pi / 2, "mode_request": 2,
                       "seq": 0x1234})
    h = ref_count(0.9, 0.0, 1.5, 16)
    th = ref_count(math.pi / 2, 0.0, math.pi, 16)
    assert data == bytes([h >> 8, h & 0xFF, th >> 8, th & 0xFF, 2, 0, 0x12, 0x34])
    st = db.get_message_by_name("STATUS")
    data = st.encode({"mode": 3, "mpc_code": -2, "mpc_iters": 17, "faults": 0xABCDEF,
                      "seq": 0xFFFE})
    assert data == bytes([3, 0xFE, 17, 0xAB, 0xCD, 0xEF, 0xFF, 0xFE])


def test_cmd_vectors_against_independent_packer(gen: ModuleType, db: Any,
                                                 vectors: dict) -> None:
    assert len(vectors["cmd"]) >= 50
    for v in vectors["cmd"]:
        counts = [ref_count(v["phys"][k], lo, hi, bits, 0xFFFE if k == "p_des" else None)
                  for k, (lo, hi, bits) in MIT_CMD.items()]
        want = katz_pack_cmd(*counts)
        assert bytes.fromhex(v["data"]) == want, v["name"]
        assert gen.encode_frame(db, f"MIT_CMD_{v['motor']}", v["phys"]) == want, v["name"]
        name, dec = gen.decode_frame(db, v["id"], want)
        assert name == f"MIT_CMD_{v['motor']}"
        for k, (lo, hi, bits) in MIT_CMD.items():
            q = (hi - lo) / (2**bits - 1)
            assert dec[k] == pytest.approx(v["decoded"][k], abs=1e-12)
            assert abs(dec[k] - v["clamped"][k]) <= 0.5 * q + 1e-12, (v["name"], k)
    # A few by hand: zero command (ties at 2047.5/32767.5 round to even), and the top.
    by_name = {v["name"]: v["data"] for v in vectors["cmd"]}
    assert by_name["zero"] == "8000800000000800"
    assert by_name["all_min"] == "0000000000000000"
    assert by_name["all_max"] == "fffeffffffffffff"
    assert by_name["special_lookalike_enter"] == "fffefffffffffffc"


def test_reply_and_ref_status_vectors(gen: ModuleType, db: Any, vectors: dict) -> None:
    for v in vectors["reply"]:
        m = v["motor"]
        counts = [ref_count(v["phys"][k], lo, hi, bits) for k, (lo, hi, bits) in
                  MIT_REPLY.items()]
        want = katz_pack_reply(m, *counts)
        assert bytes.fromhex(v["data"]) == want, v["name"]
        assert gen.encode_frame(db, f"MIT_REPLY_{m}", v["phys"]) == want
        _, dec = gen.decode_frame(db, 0x10 + m, want)
        assert dec["motor_id"] == m
        for k, (lo, hi, bits) in MIT_REPLY.items():
            assert abs(dec[k] - v["clamped"][k]) <= 0.5 * (hi - lo) / (2**bits - 1) + 1e-12
    for v in vectors["ref"]:
        assert gen.encode_frame(db, "REF", v["phys"]).hex() == v["data"], v["name"]
        _, dec = gen.decode_frame(db, 0x20, bytes.fromhex(v["data"]))
        for k, (lo, hi, bits) in REF.items():
            assert abs(dec[k] - v["clamped"][k]) <= 0.5 * (hi - lo) / (2**bits - 1) + 1e-12
        assert (dec["mode_request"], dec["seq"]) == (v["phys"]["mode_request"],
                                                     v["phys"]["seq"])
    for v in vectors["status"]:
        p = v["phys"]
        sig = gen.status_signals(p["mode"], p["mpc_code"], p["mpc_iters"], p["faults"],
                                 p["seq"])
        assert sig["mpc_iters"] == min(p["mpc_iters"], 255)
        assert sig["faults"] == p["faults"] % (1 << 24)
        assert gen.encode_frame(db, "STATUS", sig).hex() == v["data"], v["name"]
        assert gen.decode_frame(db, 0x21, bytes.fromhex(v["data"]))[1] == v["decoded"]


def test_reject_vectors_and_dlc(gen: ModuleType, db: Any, vectors: dict) -> None:
    """Every reject vector is refused with its reason (the C test checks the same table)."""
    assert {v["error"] for v in vectors["reject"]} == {"dlc", "id", "special", "range"}
    for v in vectors["reject"]:
        with pytest.raises(gen.WireError) as e:
            gen.decode_frame(db, v["id"], bytes.fromhex(v["data"]))
        assert e.value.reason == v["error"], v["name"]
    # Why decode_frame checks the DLC itself: cantools refuses short data but accepts extra.
    cmd = db.get_message_by_name("MIT_CMD_1")
    ok = cmd.encode({"p_des": 0.0, "v_des": 0.0, "kp": 0.0, "kd": 0.0, "t_ff": 0.0})
    with pytest.raises(Exception):
        cmd.decode(ok[:7])
    assert cmd.decode(ok + b"\x00")["p_des"] == pytest.approx(0.0, abs=2e-4)


def test_special_vectors(gen: ModuleType, vectors: dict) -> None:
    assert {bytes.fromhex(v["data"]) for v in vectors["special"]} == SPECIALS
    assert len(vectors["special"]) == 9
    for v in vectors["special"]:
        assert gen.special_kind(bytes.fromhex(v["data"])) == v["kind"]
    assert gen.special_kind(bytes.fromhex("fffffffffffffffb")) is None
    assert gen.special_kind(bytes.fromhex("fffffffffffffc")) is None  # 7 bytes


def test_no_clamped_command_equals_a_special_frame(gen: ModuleType, db: Any) -> None:
    """Property over every combination of extreme values and many random ones: the packed
    command is never a special frame, and its p_des count is at most 0xFFFE."""
    ext = {k: [-1e300, lo - 1.0, lo, math.nextafter(lo, hi), 0.0, math.nextafter(hi, lo),
               hi, hi + 1e-9, hi + 1.0, 1e300]
           for k, (lo, hi, _) in MIT_CMD.items()}
    # t_ff values whose count is FC, FD, FE (the special frames' last byte).
    lo, hi, bits = MIT_CMD["t_ff"]
    ext["t_ff"] += [lo + c * (hi - lo) / 4095 for c in (0xFFC, 0xFFD, 0xFFE)]
    msg = "MIT_CMD_1"
    n = 0
    for combo in itertools.product(*ext.values()):
        data = gen.encode_frame(db, msg, dict(zip(MIT_CMD, combo)))
        assert data not in SPECIALS and data[:2] != b"\xff\xff"
        n += 1
    rng = random.Random(7)
    for _ in range(20000):
        vals = {k: rng.uniform(lo - 0.5 * (hi - lo), hi + 0.5 * (hi - lo))
                for k, (lo, hi, _) in MIT_CMD.items()}
        data = gen.encode_frame(db, f"MIT_CMD_{rng.randint(1, 3)}", vals)
        assert data not in SPECIALS and data[:2] != b"\xff\xff"
    assert n == 10**4 * 13
    # And the reserved count is refused on receipt.
    with pytest.raises(gen.WireError) as e:
        gen.decode_frame(db, 2, bytes.fromhex("ffff7ff000000800"))
    assert e.value.reason == "range"


def test_refused_values(gen: ModuleType, db: Any) -> None:
    base = {"p_des": 0.0, "v_des": 0.0, "kp": 0.0, "kd": 0.0, "t_ff": 0.0}
    for bad in (math.nan, math.inf, -math.inf):
        with pytest.raises(gen.WireError) as e:
            gen.encode_frame(db, "MIT_CMD_1", {**base, "kd": bad})
        assert e.value.reason == "numeric"
    # Integer fields are not clamped: a mode request of 3 must not become 2 (reset).
    with pytest.raises(gen.WireError) as e:
        gen.encode_frame(db, "REF", {"h_ref": 0.9, "torso_ref": 1.5, "mode_request": 3,
                                     "seq": 0})
    assert e.value.reason == "range"
    with pytest.raises(gen.WireError):
        gen.encode_frame(db, "MIT_REPLY_2", {"motor_id": 1, "p": 0.0, "v": 0.0, "t": 0.0})


def test_velocity_quantum(db: Any) -> None:
    """SPEC: velocity about 0.03 rad/s per count."""
    s = db.get_message_by_name("MIT_CMD_1").get_signal_by_name("v_des")
    assert s.scale == pytest.approx(0.0317, abs=1e-4)


# ---------------------------------------------------------------- LCM
LCM_TYPES = {
    "joint_state_t": (["utime", "seq", "q", "qd"], ">qq3d3d"),
    "joint_command_t": (["utime", "seq", "tau", "mode", "mpc_code", "mpc_iters",
                         "mpc_grad_norm", "faults"], ">qq3dbbhdi"),
    "reference_t": (["utime", "h_ref", "torso_ref", "mode_request"], ">qddb"),
    "controller_status_t": (["utime", "seq", "alip", "plan", "faults", "mode",
                             "n_bad_fingerprint", "n_truncated", "n_out_of_range", "n_stale",
                             "n_duplicate", "tick_us", "mpc_us"], ">qq2d2dib5i2d"),
    "bench_record_t": (["seq", "t_s", "q", "qd", "tau", "h_ref", "torso_ref", "enable",
                        "fresh", "mode", "faults", "mpc_code", "mpc_iters", "mpc_grad_norm",
                        "mpc_solved", "solve_us", "alip", "plan"], ">qd3d3d3dddbbiiiidbd2d2d"),
}
# The values tests/lcm/lcm_dump.c fills in.
FIXED: dict[str, dict[str, Any]] = {
    "joint_state_t": {"utime": 1234567890123, "seq": 42, "q": [0.9381, 1.3832, -0.7505],
                      "qd": [0.125, -2.5, 1e-3]},
    "joint_command_t": {"utime": 1234567890123, "seq": 42, "tau": [-35.5, 120.25, -0.001],
                        "mode": 2, "mpc_code": -3, "mpc_iters": 300, "mpc_grad_norm": 1.5e-7,
                        "faults": -2147483643},
    "reference_t": {"utime": -1, "h_ref": 0.9, "torso_ref": 1.5707963267948966,
                    "mode_request": 1},
    "controller_status_t": {"utime": 9007199254740993, "seq": -7, "alip": [0.0125, -1.75],
                            "plan": [-1.5, 12.0], "faults": 0x7FFFFFFF, "mode": -128,
                            "n_bad_fingerprint": 1, "n_truncated": 2, "n_out_of_range": 3,
                            "n_stale": 4, "n_duplicate": 5, "tick_us": 35.25,
                            "mpc_us": 410.5},
    "bench_record_t": {"seq": 1499, "t_s": 1.499, "q": [0.9381, 1.3832, -0.7505],
                       "qd": [0.125, -2.5, 1e-3], "tau": [-35.5, 250.0, -0.001],
                       "h_ref": 0.8, "torso_ref": 1.5707963267948966, "enable": True,
                       "fresh": False, "mode": 3, "faults": -2147483643, "mpc_code": -2,
                       "mpc_iters": 30, "mpc_grad_norm": 1.5e-7, "mpc_solved": True,
                       "solve_us": 12.75, "alip": [0.0125, -1.75], "plan": [-1.5, 12.0]},
}


def lcm_hash(members: list[tuple[str, str, list[str]]]) -> int:
    """LCM's type fingerprint (lcm-gen's algorithm), for structs of primitives only."""
    mask = (1 << 64) - 1

    def s64(v: int) -> int:
        v &= mask
        return v - (1 << 64) if v >> 63 else v

    def upd(v: int, c: int) -> int:
        return s64(s64((v << 8) ^ (v >> 55)) + c)

    def upd_str(v: int, s: str) -> int:
        v = upd(v, len(s))
        for ch in s.encode():
            v = upd(v, ch)
        return v

    v = 0x12345678
    for name, typ, dims in members:
        v = upd_str(upd_str(v, name), typ)
        v = upd(v, len(dims))
        for d in dims:
            v = upd_str(upd(v, 0), d)  # mode 0: constant size
    v &= mask
    return ((v << 1) & mask) + (v >> 63)  # _get_hash_recursive's rotate


def parse_lcm(path: Path) -> tuple[str, list[tuple[str, str, list[str]]]]:
    text = re.sub(r"//[^\n]*", "", path.read_text())
    assert re.search(r"^\s*package\s+tpm\s*;", text, re.M)
    struct_name = re.search(r"struct\s+(\w+)", text).group(1)  # type: ignore[union-attr]
    body = text[text.index("{") + 1:text.rindex("}")]
    members = []
    for m in re.finditer(r"(\w+)\s+(\w+)\s*((?:\[\s*\w+\s*\])*)\s*;", body):
        dims = re.findall(r"\[\s*(\w+)\s*\]", m.group(3))
        members.append((m.group(2), m.group(1), dims))
    return struct_name, members


@pytest.fixture(scope="module")
def lcm_build() -> Path:
    """Builds (through the Makefile rule, so the rule itself is tested) the generated code
    and the C dump tool; returns the build folder."""
    subprocess.run(["make", "-s", "-C", str(ROOT), "lcm-dump"], check=True)
    return ROOT / "build"


@pytest.fixture(scope="module")
def tpm(lcm_build: Path) -> ModuleType:
    path = str(lcm_build / "lcmgen" / "python")
    if path not in sys.path:
        sys.path.insert(0, path)
    return importlib.import_module("tpm")


@pytest.fixture(scope="module")
def c_dump(lcm_build: Path) -> dict[str, tuple[str, bytes]]:
    out = subprocess.run([str(lcm_build / "wire" / "lcm_dump")], check=True,
                         capture_output=True, text=True).stdout
    rows = {}
    for line in out.splitlines():
        name, fp, data = line.split()
        rows[name.removeprefix("tpm_")] = (fp, bytes.fromhex(data))
    return rows


def c_decode(lcm_build: Path, type_name: str, data: bytes) -> tuple[int, bytes]:
    out = subprocess.run([str(lcm_build / "wire" / "lcm_dump"), "decode", f"tpm_{type_name}",
                          data.hex()], check=True, capture_output=True, text=True).stdout
    parts = out.split()
    return int(parts[0]), bytes.fromhex(parts[1]) if len(parts) > 1 else b""


def py_msg(tpm: ModuleType, type_name: str) -> Any:
    msg = getattr(tpm, type_name)()
    for k, v in FIXED[type_name].items():
        setattr(msg, k, v)
    return msg


def flat(values: dict[str, Any]) -> list[Any]:
    out: list[Any] = []
    for v in values.values():
        out.extend(v if isinstance(v, list) else [v])
    return out


def test_lcm_sources_define_the_spec_fields() -> None:
    files = sorted((ROOT / "lcm" / "tpm").glob("*.lcm"))
    assert {p.stem for p in files} == set(LCM_TYPES)
    for p in files:
        name, members = parse_lcm(p)
        assert name == p.stem
        assert [m[0] for m in members] == LCM_TYPES[name][0]


@pytest.mark.parametrize("type_name", list(LCM_TYPES))
def test_lcm_fingerprints_and_bytes_agree(tpm: ModuleType, c_dump: dict, type_name: str
                                          ) -> None:
    """C and Python lcm-gen code: same fingerprint, same bytes; both equal an independent
    fingerprint (from the .lcm source) and an independent struct layout."""
    cls = getattr(tpm, type_name)
    assert list(cls.__slots__) == LCM_TYPES[type_name][0]
    _, members = parse_lcm(ROOT / "lcm" / "tpm" / f"{type_name}.lcm")
    fp_ref = lcm_hash(members)
    fp_c, data_c = c_dump[type_name]
    assert int(fp_c, 16) == fp_ref
    assert cls._get_packed_fingerprint() == struct.pack(">Q", fp_ref)
    data_py = py_msg(tpm, type_name).encode()
    body = struct.pack(LCM_TYPES[type_name][1], *flat(FIXED[type_name]))
    assert data_py == struct.pack(">Q", fp_ref) + body
    assert data_c == data_py


@pytest.mark.parametrize("type_name", list(LCM_TYPES))
def test_lcm_c_decodes_python_and_rejects_bad(tpm: ModuleType, lcm_build: Path,
                                              type_name: str) -> None:
    cls = getattr(tpm, type_name)
    data = py_msg(tpm, type_name).encode()
    rc, again = c_decode(lcm_build, type_name, data)
    assert rc == len(data) and again == data
    back = cls.decode(data)
    for k, v in FIXED[type_name].items():
        got = getattr(back, k)
        assert (list(got) if isinstance(v, list) else got) == v, k
    # Truncated: refused by C (negative) and by Python (struct error).
    rc, _ = c_decode(lcm_build, type_name, data[:-1])
    assert rc < 0
    with pytest.raises(struct.error):
        cls.decode(data[:-1])
    # Wrong fingerprint: refused by both.
    bad = bytes([data[0] ^ 0x01]) + data[1:]
    rc, _ = c_decode(lcm_build, type_name, bad)
    assert rc < 0
    with pytest.raises(ValueError):
        cls.decode(bad)


def test_lcm_fingerprints_are_distinct(tpm: ModuleType) -> None:
    fps = {getattr(tpm, t)._get_packed_fingerprint() for t in LCM_TYPES}
    assert len(fps) == len(LCM_TYPES)
