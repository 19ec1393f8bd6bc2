#!/usr/bin/env python3
"""Shared CAN test vectors from can/tpm.dbc, packed by cantools.

Writes tests/vectors/can_vectors.json (for pytest) and tests/c/can_vectors.h (embedded in
the C unit test tests/c/test_msg.c, so it also runs on QEMU Cortex-M without a file system).
Both are committed; `--check` exits 1 if either differs from a fresh generation.

The Python packer is cantools plus the rules of SPEC §7 that a DBC cannot state:
real-valued signals are clamped to the DBC [minimum, maximum] before quantising (the
p_des maximum already keeps count 0xFFFF free for the special frames), integer signals
must be in range, non-finite values are refused, the DLC must match, and a command ID
carrying a special frame is not a command. `encode_frame` / `decode_frame` implement
exactly that, and the tests use them.

Usage: python tools/gen_can_vectors.py [--check]
"""
from __future__ import annotations

import argparse
import json
import math
import random
import struct
import sys
from dataclasses import dataclass
from fractions import Fraction
from pathlib import Path
from typing import Any

import cantools

ROOT = Path(__file__).resolve().parents[1]
DBC_PATH = ROOT / "can" / "tpm.dbc"
JSON_PATH = ROOT / "tests" / "vectors" / "can_vectors.json"
HEADER_PATH = ROOT / "tests" / "c" / "can_vectors.h"

SEED = 20261212
SPECIAL_KINDS = {"enter": 0xFC, "exit": 0xFD, "zero": 0xFE}
CMD_FIELDS = ("p_des", "v_des", "kp", "kd", "t_ff")
REPLY_FIELDS = ("p", "v", "t")
REF_FIELDS = ("h_ref", "torso_ref")
# A float32 C build may round a count differently only this close to a tie (counts).
FLOAT_TIE_MARGIN = 0.05


class WireError(ValueError):
    """A frame or value the wire format refuses; `reason` is dlc|id|special|range|numeric."""

    def __init__(self, reason: str, detail: str) -> None:
        super().__init__(f"{reason}: {detail}")
        self.reason = reason


def load_db(path: Path = DBC_PATH) -> cantools.database.can.Database:
    return cantools.database.load_file(str(path))


def is_real_signal(sig: Any) -> bool:
    """Real-valued (scaled) signal, as opposed to an integer field with scale 1, offset 0."""
    return not (sig.scale == 1 and sig.offset == 0)


def special_frame(kind: str) -> bytes:
    return b"\xff" * 7 + bytes([SPECIAL_KINDS[kind]])


def special_kind(data: bytes) -> str | None:
    if len(data) == 8 and data[:7] == b"\xff" * 7:
        for k, v in SPECIAL_KINDS.items():
            if data[7] == v:
                return k
    return None


def clamp_signals(msg: Any, values: dict[str, float]) -> dict[str, float | int]:
    """Clamp real signals to the DBC range; refuse non-finite or out-of-range integers."""
    out: dict[str, float | int] = {}
    for sig in msg.signals:
        x = values[sig.name]
        if not math.isfinite(x):
            raise WireError("numeric", f"{msg.name}.{sig.name} = {x}")
        if is_real_signal(sig):
            out[sig.name] = min(max(float(x), sig.minimum), sig.maximum)
        else:
            if x != int(x) or not sig.minimum <= x <= sig.maximum:
                raise WireError("range", f"{msg.name}.{sig.name} = {x}")
            out[sig.name] = int(x)
    return out


def encode_frame(db: Any, name: str, values: dict[str, float]) -> bytes:
    """The Python packer: clamp, then cantools (strict)."""
    msg = db.get_message_by_name(name)
    data = msg.encode(clamp_signals(msg, values), strict=True)
    if name.startswith("MIT_CMD_") and special_kind(data) is not None:
        raise WireError("special", f"{name} packs to a special frame")  # cannot happen
    return data


def decode_frame(db: Any, frame_id: int, data: bytes) -> tuple[str, dict[str, float | int]]:
    """The Python unpacker: ID, DLC, special frame and range checks, then cantools."""
    try:
        msg = db.get_message_by_frame_id(frame_id)
    except KeyError:
        raise WireError("id", f"unknown CAN ID 0x{frame_id:03x}") from None
    if len(data) != msg.length:
        raise WireError("dlc", f"{msg.name}: {len(data)} bytes, want {msg.length}")
    if msg.name.startswith("MIT_CMD_") and special_kind(data) is not None:
        raise WireError("special", f"{msg.name}: special frame {special_kind(data)}")
    vals = msg.decode(data, decode_choices=False, scaling=True)
    for sig in msg.signals:
        tol = abs(sig.scale) * 1e-6
        if not sig.minimum - tol <= vals[sig.name] <= sig.maximum + tol:
            raise WireError("range", f"{msg.name}.{sig.name} = {vals[sig.name]}")
    return msg.name, vals


def status_signals(mode: int, mpc_code: int, mpc_iters: int, faults: int,
                   seq: int) -> dict[str, int]:
    """Status frame fields as the C packer maps them: iterations saturate, faults keep
    their low 24 bits."""
    return {"mode": mode, "mpc_code": mpc_code, "mpc_iters": min(mpc_iters, 255),
            "faults": faults & 0xFFFFFF, "seq": seq & 0xFFFF}


def f32(x: float) -> float:
    """Nearest float32 value, so the float and double C builds see the same input."""
    return struct.unpack("<f", struct.pack("<f", x))[0]


def float_exact(msg: Any, clamped: dict[str, float | int]) -> bool:
    """True if no real field is within FLOAT_TIE_MARGIN counts of a rounding tie."""
    for sig in msg.signals:
        if not is_real_signal(sig):
            continue
        y = (Fraction(clamped[sig.name]) - Fraction(sig.offset)) / Fraction(sig.scale)
        frac = y - math.floor(y)
        if abs(frac - Fraction(1, 2)) < FLOAT_TIE_MARGIN:
            return False
    return True


@dataclass
class Gen:
    db: Any
    rng: random.Random

    def real_vec(self, name: str, values: dict[str, float], label: str,
                 extra: dict[str, Any] | None = None) -> dict[str, Any]:
        msg = self.db.get_message_by_name(name)
        values = {k: (f32(v) if isinstance(v, float) else v) for k, v in values.items()}
        clamped = clamp_signals(msg, values)
        data = encode_frame(self.db, name, values)
        _, decoded = decode_frame(self.db, msg.frame_id, data)
        v: dict[str, Any] = {"name": label, "id": msg.frame_id, "phys": values,
                             "clamped": clamped, "decoded": decoded, "data": data.hex(),
                             "float_exact": float_exact(msg, clamped)}
        if extra:
            v.update(extra)
        return v

    def uniform(self, lo: float, hi: float) -> float:
        return self.rng.uniform(lo, hi)


def ranges(msg: Any) -> dict[str, tuple[float, float]]:
    return {s.name: (s.minimum, s.maximum) for s in msg.signals}


def gen_cmd(g: Gen) -> list[dict[str, Any]]:
    out = []
    r = ranges(g.db.get_message_by_name("MIT_CMD_1"))
    lo = {k: r[k][0] for k in CMD_FIELDS}
    hi = {k: r[k][1] for k in CMD_FIELDS}
    edges: list[tuple[str, dict[str, float]]] = [
        ("zero", dict.fromkeys(CMD_FIELDS, 0.0)),
        ("all_min", dict(lo)),
        ("all_max", dict(hi)),
        ("p_full_scale_12.5", {**dict.fromkeys(CMD_FIELDS, 0.0), "p_des": 12.5}),
        ("all_full_scale_top", {"p_des": 12.5, "v_des": 65.0, "kp": 500.0, "kd": 5.0,
                                "t_ff": 250.0}),
        ("special_lookalike_enter", {"p_des": 1e9, "v_des": 1e9, "kp": 1e9, "kd": 1e9,
                                     "t_ff": 250.0 - 3 * 500.0 / 4095}),
        ("special_lookalike_zero", {"p_des": 12.5, "v_des": 65.0, "kp": 500.0, "kd": 5.0,
                                    "t_ff": 250.0 - 500.0 / 4095}),
        ("huge_out_of_range", dict.fromkeys(CMD_FIELDS, 1e9)),
        ("huge_negative", dict.fromkeys(CMD_FIELDS, -1e9)),
        ("negative_gains_clamp", {"p_des": -0.5, "v_des": 0.25, "kp": -10.0, "kd": -1.0,
                                  "t_ff": 12.0}),
        ("just_outside", {"p_des": -12.5001, "v_des": 65.01, "kp": 500.1, "kd": 5.001,
                          "t_ff": -250.1}),
        ("nominal_pd", {"p_des": 0.9381, "v_des": 0.0, "kp": 50.0, "kd": 1.0, "t_ff": -35.0}),
        ("torque_only", {"p_des": 0.0, "v_des": 0.0, "kp": 0.0, "kd": 0.0, "t_ff": 123.4}),
        ("one_quantum", {"p_des": 25.0 / 65535, "v_des": 130.0 / 4095, "kp": 500.0 / 4095,
                         "kd": 5.0 / 4095, "t_ff": 500.0 / 4095}),
    ]
    for i, (label, vals) in enumerate(edges):
        out.append(g.real_vec(f"MIT_CMD_{i % 3 + 1}", vals, label, {"motor": i % 3 + 1}))
    for i in range(40):
        m = i % 3 + 1
        widen = 1.2 if i >= 30 else 1.0   # the last ten also leave the range
        vals = {k: g.uniform(lo[k] * widen - (widen - 1) * 1.0, hi[k] * widen)
                for k in CMD_FIELDS}
        out.append(g.real_vec(f"MIT_CMD_{m}", vals, f"random_{i}", {"motor": m}))
    return out


def gen_reply(g: Gen) -> list[dict[str, Any]]:
    out = []
    edges = [("zero", {"p": 0.0, "v": 0.0, "t": 0.0}),
             ("min", {"p": -12.5, "v": -65.0, "t": -250.0}),
             ("max", {"p": 12.5, "v": 65.0, "t": 250.0}),
             ("out_of_range", {"p": 40.0, "v": -1e9, "t": 251.0}),
             ("nominal", {"p": 0.9381, "v": -0.1, "t": -3.3})]
    for i, (label, vals) in enumerate(edges):
        m = i % 3 + 1
        out.append(g.real_vec(f"MIT_REPLY_{m}", {"motor_id": m, **vals}, label, {"motor": m}))
    for i in range(24):
        m = i % 3 + 1
        widen = 1.1 if i >= 18 else 1.0
        vals = {"p": g.uniform(-12.5 * widen, 12.5 * widen),
                "v": g.uniform(-65.0 * widen, 65.0 * widen),
                "t": g.uniform(-250.0 * widen, 250.0 * widen)}
        out.append(g.real_vec(f"MIT_REPLY_{m}", {"motor_id": m, **vals}, f"random_{i}",
                              {"motor": m}))
    return out


def gen_ref(g: Gen) -> list[dict[str, Any]]:
    out = []
    edges = [("nominal", 0.9, math.pi / 2, 1, 1), ("min", 0.0, 0.0, 0, 0),
             ("max", 1.5, math.pi, 2, 65535), ("out_of_range", 3.0, -1.0, 0, 258)]
    for label, h, th, req, seq in edges:
        out.append(g.real_vec("REF", {"h_ref": h, "torso_ref": th, "mode_request": req,
                                      "seq": seq}, label))
    for i in range(12):
        out.append(g.real_vec("REF", {"h_ref": g.uniform(-0.1, 1.6),
                                      "torso_ref": g.uniform(-0.1, 3.3),
                                      "mode_request": g.rng.randrange(3),
                                      "seq": g.rng.randrange(65536)}, f"random_{i}"))
    return out


def gen_status(g: Gen) -> list[dict[str, Any]]:
    msg = g.db.get_message_by_name("STATUS")
    rows = [("zero", 0, 0, 0, 0, 0), ("balance", 2, 1, 7, 0, 1234),
            ("negative_code", 3, -3, 2, 0x5, 65535), ("min_code", 1, -128, 0, 0x800001, 1),
            ("iters_saturate", 2, 127, 300, 0xFFFFFF, 0x8000),
            ("faults_high_bits_dropped", 3, 4, 255, 0x7F123456, 42)]
    for i in range(8):
        rows.append((f"random_{i}", g.rng.randrange(256), g.rng.randrange(-128, 128),
                     g.rng.randrange(400), g.rng.randrange(1 << 31), g.rng.randrange(65536)))
    out = []
    for label, mode, code, iters, faults, seq in rows:
        sig = status_signals(mode, code, iters, faults, seq)
        data = encode_frame(g.db, "STATUS", sig)
        _, dec = decode_frame(g.db, msg.frame_id, data)
        assert dec == sig
        out.append({"name": label, "id": msg.frame_id,
                    "phys": {"mode": mode, "mpc_code": code, "mpc_iters": iters,
                             "faults": faults, "seq": seq},
                    "decoded": dec, "data": data.hex()})
    return out


def gen_special(g: Gen) -> list[dict[str, Any]]:
    return [{"motor": m, "id": m, "kind": k, "data": special_frame(k).hex()}
            for m in (1, 2, 3) for k in SPECIAL_KINDS]


def gen_reject(g: Gen) -> list[dict[str, Any]]:
    """Frames every receiver must refuse, with the reason (bc_msg.c and decode_frame)."""
    ok_cmd = encode_frame(g.db, "MIT_CMD_1", dict.fromkeys(CMD_FIELDS, 0.0))
    ok_reply = encode_frame(g.db, "MIT_REPLY_2", {"motor_id": 2, "p": 0.0, "v": 0.0,
                                                  "t": 0.0})
    ok_ref = encode_frame(g.db, "REF", {"h_ref": 0.9, "torso_ref": 1.5, "mode_request": 1,
                                        "seq": 7})
    ok_status = encode_frame(g.db, "STATUS", status_signals(2, 0, 1, 0, 9))
    rows = [
        ("cmd_short", "cmd", 1, ok_cmd[:7], "dlc"),
        ("cmd_long", "cmd", 1, ok_cmd + b"\x00", "dlc"),
        ("cmd_empty", "cmd", 2, b"", "dlc"),
        ("cmd_special_enter", "cmd", 3, special_frame("enter"), "special"),
        ("cmd_special_zero", "cmd", 1, special_frame("zero"), "special"),
        ("cmd_reserved_p_count", "cmd", 2, b"\xff\xff" + ok_cmd[2:], "range"),
        ("cmd_unknown_id", "cmd", 4, ok_cmd, "id"),
        ("reply_short", "reply", 0x12, ok_reply[:5], "dlc"),
        ("reply_long", "reply", 0x12, ok_reply + b"\x00\x00", "dlc"),
        ("reply_wrong_motor_byte", "reply", 0x13, ok_reply, "range"),
        ("reply_motor_byte_zero", "reply", 0x12, b"\x00" + ok_reply[1:], "range"),
        ("reply_unknown_id", "reply", 0x14, ok_reply, "id"),
        ("ref_short", "ref", 0x20, ok_ref[:6], "dlc"),
        ("ref_bad_mode_request", "ref", 0x20, ok_ref[:4] + b"\x03" + ok_ref[5:], "range"),
        ("ref_wrong_id", "ref", 0x22, ok_ref, "id"),
        ("status_long", "status", 0x21, ok_status + b"\x00", "dlc"),
        ("status_short", "status", 0x21, ok_status[:4], "dlc"),
    ]
    return [{"name": n, "kind": k, "id": i, "data": d.hex(), "error": e}
            for n, k, i, d, e in rows]


def generate(db: Any | None = None) -> dict[str, Any]:
    db = db or load_db()
    g = Gen(db, random.Random(SEED))
    return {
        "about": "Generated by tools/gen_can_vectors.py from can/tpm.dbc with cantools; "
                 "do not edit. phys: input, clamped: after the range clamp, decoded: "
                 "cantools decode of data. float_exact: no field within "
                 f"{FLOAT_TIE_MARGIN} counts of a rounding tie.",
        "cmd": gen_cmd(g), "reply": gen_reply(g), "ref": gen_ref(g),
        "status": gen_status(g), "special": gen_special(g), "reject": gen_reject(g),
    }


def to_json(vec: dict[str, Any]) -> str:
    return json.dumps(vec, indent=1, sort_keys=False) + "\n"


def _c_num(x: float | int) -> str:
    r = repr(float(x))
    return r if ("e" in r or "." in r or "inf" in r) else r + ".0"


def _c_bytes(h: str) -> str:
    b = bytes.fromhex(h)
    return "{" + ", ".join(f"0x{c:02X}" for c in b) + "}"


ERR_C = {"dlc": "BC_ERR_MSG_DLC", "id": "BC_ERR_MSG_ID", "special": "BC_ERR_MSG_SPECIAL",
         "range": "BC_ERR_MSG_RANGE"}
KIND_C = {"cmd": 0, "reply": 1, "ref": 2, "status": 3}
SPECIAL_C = {"enter": "BC_MSG_SPECIAL_ENTER", "exit": "BC_MSG_SPECIAL_EXIT",
             "zero": "BC_MSG_SPECIAL_ZERO"}


def to_header(vec: dict[str, Any]) -> str:
    L = ["/* Generated by tools/gen_can_vectors.py from can/tpm.dbc (cantools); do not edit.",
         " * The same vectors as tests/vectors/can_vectors.json. in: physical input,",
         " * clamped: after the range clamp, decoded: cantools decode of data (all in the field",
         " * order of the struct comment). float_exact: a float32 build must give the same bytes",
         " * (no field near a rounding tie). */",
         "#ifndef BC_CAN_VECTORS_H", "#define BC_CAN_VECTORS_H", "#include <stdint.h>",
         '#include "bc_msg.h"', "",
         "typedef struct {",
         "    const char *name;",
         "    int motor;             /* 1..3 (0 for ref) */",
         "    uint32_t id;",
         "    double in[5];          /* cmd: p_des v_des kp kd t_ff; reply: p v t; ref: h torso */",
         "    double clamped[5];",
         "    double decoded[5];",
         "    int ints[2];           /* ref: mode_request, seq */",
         "    uint8_t dlc;",
         "    uint8_t data[8];",
         "    int float_exact;",
         "} bc_vec_real_t;", "",
         "typedef struct {",
         "    const char *name;",
         "    long in[5];            /* mode, mpc_code, mpc_iters, faults, seq (before mapping) */",
         "    long decoded[5];",
         "    uint8_t data[8];",
         "} bc_vec_status_t;", "",
         "typedef struct { int motor; bc_msg_special_t kind; uint8_t data[8]; } bc_vec_special_t;",
         "",
         "typedef struct {",
         "    const char *name;",
         "    int kind;              /* 0 cmd, 1 reply, 2 ref, 3 status */",
         "    uint32_t id;",
         "    uint8_t dlc;",
         "    uint8_t data[8];       /* first dlc bytes (at most 8) */",
         "    int err;               /* expected error code */",
         "} bc_vec_reject_t;", ""]

    def real_rows(name: str, rows: list[dict[str, Any]], fields: tuple[str, ...],
                  ints: tuple[str, ...] = ()) -> None:
        L.append(f"static const bc_vec_real_t bc_vec_{name}[] = {{")
        for v in rows:
            def arr(d: dict[str, Any]) -> str:
                xs = [_c_num(d[f]) for f in fields] + ["0.0"] * (5 - len(fields))
                return "{" + ", ".join(xs) + "}"
            iv = [str(int(v["phys"][k])) for k in ints] + ["0"] * (2 - len(ints))
            dlc = len(bytes.fromhex(v["data"]))
            L.append(f'    {{"{v["name"]}", {v.get("motor", 0)}, 0x{v["id"]:03X}u, '
                     f'{arr(v["phys"])},\n     {arr(v["clamped"])},\n     {arr(v["decoded"])},'
                     f'\n     {{{", ".join(iv)}}}, {dlc}, {_c_bytes(v["data"])}, '
                     f'{1 if v["float_exact"] else 0}}},')
        L.append("};")
        L.append(f"#define BC_VEC_N_{name.upper()} {len(rows)}")
        L.append("")

    real_rows("cmd", vec["cmd"], CMD_FIELDS)
    real_rows("reply", vec["reply"], REPLY_FIELDS)
    real_rows("ref", vec["ref"], REF_FIELDS, ("mode_request", "seq"))
    sf = ("mode", "mpc_code", "mpc_iters", "faults", "seq")
    L.append("static const bc_vec_status_t bc_vec_status[] = {")
    for v in vec["status"]:
        a = ", ".join(f'{int(v["phys"][k])}L' for k in sf)
        b = ", ".join(f'{int(v["decoded"][k])}L' for k in sf)
        L.append(f'    {{"{v["name"]}", {{{a}}}, {{{b}}}, {_c_bytes(v["data"])}}},')
    L += ["};", f"#define BC_VEC_N_STATUS {len(vec['status'])}", ""]
    L.append("static const bc_vec_special_t bc_vec_special[] = {")
    for v in vec["special"]:
        L.append(f'    {{{v["motor"]}, {SPECIAL_C[v["kind"]]}, {_c_bytes(v["data"])}}},')
    L += ["};", f"#define BC_VEC_N_SPECIAL {len(vec['special'])}", ""]
    L.append("static const bc_vec_reject_t bc_vec_reject[] = {")
    for v in vec["reject"]:
        b = bytes.fromhex(v["data"])
        shown = b[:8] if b else b"\x00"
        L.append(f'    {{"{v["name"]}", {KIND_C[v["kind"]]}, 0x{v["id"]:03X}u, {len(b)}, '
                 f'{_c_bytes(shown.hex())}, {ERR_C[v["error"]]}}},')
    L += ["};", f"#define BC_VEC_N_REJECT {len(vec['reject'])}", "", "#endif", ""]
    return "\n".join(L)


def outputs() -> dict[Path, str]:
    vec = generate()
    return {JSON_PATH: to_json(vec), HEADER_PATH: to_header(vec)}


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true",
                    help="exit 1 if the committed files differ from a fresh generation")
    args = ap.parse_args(argv)
    stale = []
    for path, text in outputs().items():
        if args.check:
            if not path.exists() or path.read_text() != text:
                stale.append(path.relative_to(ROOT))
        else:
            path.parent.mkdir(parents=True, exist_ok=True)
            path.write_text(text)
            print(f"wrote {path.relative_to(ROOT)}")
    if stale:
        print("stale (run tools/gen_can_vectors.py): " + ", ".join(map(str, stale)))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
