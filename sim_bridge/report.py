"""`make demo`: RIST, HVT and EDT with the firmware core in the loop, and a short report.

`demo(out)` runs the three scenarios of tests/scenarios/ in parallel (inproc transport),
each into out/<name>/ (run.npz, run.json, plots, run.mp4), writes out/summary.json and
out/report.md (a summary table, then per scenario its figures and video, linked relative
to the report), prints the table and, as the last line, the output folder.

The default folder is build/demo/<timestamp>; build/demo/latest links to the newest.
"""
from __future__ import annotations

import concurrent.futures as cf
import datetime as _dt
import os
import sys
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parent.parent
DEMO_SCENARIOS = ("rist", "hvt", "edt")
VIDEO_SIZE = (480, 360)


def _demo_one(name: str, out_dir: str, duration: float | None, video: bool,
              fps: float) -> dict[str, Any]:
    from .runner import load_scenario, make_transport, run_scenario

    scn = load_scenario(REPO / "tests" / "scenarios" / f"{name}.toml", duration)
    tr = make_transport("inproc", scn.controller)
    try:
        return run_scenario(scn, 0, tr, Path(out_dir) / name, plots=True, video=video,
                            video_kw={"fps": fps, "width": VIDEO_SIZE[0],
                                      "height": VIDEO_SIZE[1]})
    finally:
        tr.close()


def _g(d: dict | None, *keys: str) -> Any:
    for k in keys:
        if not isinstance(d, dict):
            return None
        d = d.get(k)
    return d


def _f(x: Any, scale: float = 1.0, digits: int = 2) -> str:
    return "-" if x is None else f"{x * scale:.{digits}f}"


def failure_reasons(r: dict[str, Any]) -> list[str]:
    """Why a run is not clean, in words (empty for a clean run)."""
    from .core import FAULT_BITS

    out = []
    if r.get("faults"):
        names = [n for b, n in FAULT_BITS.items() if r["faults"] & b]
        out.append(f"fault 0x{r['faults']:02x} ({', '.join(names)})")
    if r.get("joint_limit_hits"):
        out.append(f"joint limit {r['joint_limit_hits']} ticks")
    if r.get("torque_over_limit"):
        out.append(f"torque over limit {r['torque_over_limit']} ticks")
    fv = r.get("foot_violations") or {}
    if fv.get("tipped") or fv.get("slipped"):
        out.append(f"foot: tipped {fv.get('tipped', 0)}, slipped {fv.get('slipped', 0)}")
    if r.get("branch_flip"):
        out.append("branch flip")
    if r.get("settle_time_s") is None:
        out.append("never settled")
    return out


def _extra(r: dict[str, Any]) -> str:
    why = "; ".join(failure_reasons(r)) if not r.get("success") else ""
    more = _extra_kind(r)
    return "; ".join(x for x in (why, more) if x)


def _extra_kind(r: dict[str, Any]) -> str:
    if r.get("kind") == "hvt":
        steps = [s for s in r.get("steps", []) if s.get("h_from_m") is not None]
        return "; ".join(f"{s['h_from_m']:.2f}->{s['h_to_m']:.2f} m: overshoot "
                         f"{_f(s['overshoot_m'], 1e3, 1)} mm, settle {_f(s['settle_s'])} s"
                         for s in steps)
    if r.get("kind") in ("edt", "push"):
        return (f"impulse {_f(r.get('impulse_ns'), 1, 4)} N s, recovered "
                f"{r.get('recovered')}, in {_f(r.get('recovery_time_s'))} s")
    return ""


COLUMNS = ("scenario", "success", "settle s", "final |x_c| mm", "final |h-h_ref| mm",
           "final |torso| rad", "max |tau| N m", "MPC codes", "step us p50/p99", "notes")


def rows(results: dict[str, dict[str, Any]]) -> list[tuple[str, ...]]:
    out = []
    for name, r in results.items():
        if "error" in r:
            out.append((name, "ERROR", "-", "-", "-", "-", "-", "-", "-", r["error"][:80]))
            continue
        fe = r["final_error"]
        codes = " ".join(f"{c}:{n}" for c, n in _g(r, "mpc", "break_codes").items())
        su = _g(r, "mpc", "solve_us")
        out.append((name, str(r["success"]), _f(r["settle_time_s"]),
                    _f(fe["x_c_m"], 1e3), _f(fe["h_m"], 1e3), _f(fe["torso_rad"], 1, 4),
                    "/".join(_f(x, 1, 0) for x in r["max_abs_torque_nm"]), codes,
                    f"{_f(su['p50'], 1, 1)}/{_f(su['p99'], 1, 1)}", _extra(r)))
    return out


def text_table(rs: list[tuple[str, ...]]) -> str:
    """The table without its notes column; the notes follow it, one line per scenario."""
    cols = COLUMNS[:-1]
    w = [max(len(c), *(len(r[i]) for r in rs)) for i, c in enumerate(cols)]
    fmt = "  ".join(f"{{:<{n}}}" for n in w)
    lines = [fmt.format(*cols), fmt.format(*("-" * n for n in w))]
    lines += [fmt.format(*r[:-1]) for r in rs]
    lines += [f"{r[0]}: {r[-1]}" for r in rs if r[-1]]
    return "\n".join(x.rstrip() for x in lines)


def markdown(results: dict[str, dict[str, Any]], wall_s: float) -> str:
    rs = rows(results)
    lines = ["# Balance controller demo", "",
             f"RIST, HVT and EDT (tests/scenarios/), run 0 of each, firmware core in the loop "
             f"(in-process transport), 1 kHz control, MuJoCo timestep 1 ms. "
             f"Generated {_dt.datetime.now().isoformat(timespec='seconds')} in {wall_s:.0f} s.",
             "", "| " + " | ".join(c.replace("|", "\\|") for c in COLUMNS) + " |",
             "|" + "---|" * len(COLUMNS)]
    lines += ["| " + " | ".join(c.replace("|", "\\|") for c in r) + " |" for r in rs]
    lines += ["", "Pass criteria: SPEC section 9 (settled: |x_c| < 5 mm, |h - h_ref| < 5 mm, "
              "torso error < 0.01 rad; no joint limit, torque limit, foot violation, branch "
              "flip or fault). Step time is the whole controller tick measured on the host.",
              ""]
    for name, r in results.items():
        lines += [f"## {name}", ""]
        if "error" in r:
            lines += ["```", r["error"], "```", ""]
            continue
        files = r.get("files", {})
        if files.get("video"):
            lines += [f"Video: [{name}/{files['video']}]({name}/{files['video']})", ""]
        elif r.get("video_error"):
            lines += [f"Video failed: `{r['video_error'][-200:]}`", ""]
        lines += [f"Run JSON: [{name}/run.json]({name}/run.json)", ""]
        for p in files.get("plots", []):
            lines.append(f"![{name} {Path(p).stem}]({name}/{p})")
        lines.append("")
    return "\n".join(lines)


def _default_out() -> Path:
    stamp = _dt.datetime.now().strftime("%Y%m%d-%H%M%S")
    return REPO / "build" / "demo" / stamp


def _link_latest(out: Path) -> None:
    latest = out.parent / "latest"
    try:
        if latest.is_symlink() or latest.exists():
            if not latest.is_symlink():
                return                                  # a real folder: leave it alone
            latest.unlink()
        latest.symlink_to(out.name, target_is_directory=True)
    except OSError:
        pass


def demo(out: Path | None = None, duration: float | None = None, workers: int = 3,
         video: bool = True, fps: float = 25.0, names: tuple[str, ...] = DEMO_SCENARIOS) -> int:
    from .runner import json_dumps, load_scenario

    for n in names:                              # refuse a broken file before any run
        load_scenario(REPO / "tests" / "scenarios" / f"{n}.toml", duration)
    default = out is None
    out = Path(out) if out is not None else _default_out()
    out.mkdir(parents=True, exist_ok=True)
    if default:
        _link_latest(out)
    t0 = time.perf_counter()
    results: dict[str, dict[str, Any]] = {}
    with cf.ProcessPoolExecutor(max_workers=max(1, min(workers, len(names)))) as ex:
        futs = {n: ex.submit(_demo_one, n, str(out), duration, video, fps) for n in names}
        for n in names:
            try:
                results[n] = futs[n].result()
            except Exception as e:  # noqa: BLE001 - report it, keep the other scenarios
                results[n] = {"error": f"{type(e).__name__}: {e}"}
            print(f"demo: {n} done", file=sys.stderr)
    wall = time.perf_counter() - t0
    (out / "summary.json").write_text(json_dumps(
        {"wall_s": round(wall, 1), "scenarios": results}, indent=2) + "\n")
    (out / "report.md").write_text(markdown(results, wall))
    print(text_table(rows(results)))
    print(f"report: {os.path.relpath(out / 'report.md')}  ({wall:.0f} s)")
    print(out)
    return 1 if any("error" in r for r in results.values()) else 0
