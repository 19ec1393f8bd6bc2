"""Command line of the bench: `python -m sim_bridge COMMAND ...`.

    run SCENARIO.toml [--transport inproc|lcm|can|pil] [--out DIR] [--seed N] [--video]
        one run (run index N of the scenario, default 0); the run JSON is the last line
        (pil: the image on the emulated Cortex-M4F, its timing under "pil"; docs/pil.md)
    campaign SCENARIO.toml [--runs N] [--workers K] [--executor local|dask://HOST:PORT]
        N runs (indices 0..N-1) in parallel; summary table, then a JSON last line
    push-sweep SCENARIO.toml [--iters N]
        largest recovered push impulse in +x and -x by bisection; JSON last line
    demo [--out DIR]
        RIST, HVT, EDT with plots, videos and a markdown report; the folder is the last line
    hil ...
        the HIL bench (sim_bridge.hil.cli), when installed

Every command takes --duration S to shorten the scenario for quick runs. A malformed
scenario is refused before any simulation, with exit status 2.
"""
from __future__ import annotations

import argparse
import dataclasses
import importlib
import importlib.util
import os
import sys
from pathlib import Path

from .scenario import ScenarioError

REPO = Path(__file__).resolve().parent.parent
EXIT_USAGE = 2


def _fail(msg: str) -> int:
    print(f"sim_bridge: error: {msg}", file=sys.stderr)
    return EXIT_USAGE


def _scenario(a: argparse.Namespace):
    from .runner import load_scenario
    return load_scenario(a.scenario, a.duration)


def _executor_ok(spec: str) -> bool:
    return spec == "local" or (spec.startswith("dask://") and len(spec) > len("dask://"))


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("scenario", type=Path, help="scenario TOML file")
    p.add_argument("--duration", type=float, default=None, metavar="S",
                   help="override the scenario's duration_s (quick runs)")
    p.add_argument("--transport", default="inproc", choices=("inproc", "lcm", "can", "pil"))
    p.add_argument("--out", type=Path, default=None, metavar="DIR")


ORACLE_HELP = ("diagnostic (inproc): tell the controller each run's plant masses and "
               "lengths, to separate estimation from the recovery's own limits")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m sim_bridge", description=__doc__,
                                 formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = ap.add_subparsers(dest="cmd", required=True)

    p = sub.add_parser("run", help="one closed-loop run")
    _common(p)
    p.add_argument("--seed", "--run-index", type=int, default=0, metavar="N", dest="seed",
                   help="run index N of the scenario (a campaign's failing seed)")
    p.add_argument("--base-seed", type=int, default=None,
                   help="override the scenario file's seed")
    p.add_argument("--video", action="store_true", help="also render DIR/run.mp4")
    p.add_argument("--no-plots", action="store_true")
    p.add_argument("--oracle-model", action="store_true", help=ORACLE_HELP)

    p = sub.add_parser("campaign", help="many runs in parallel")
    _common(p)
    p.add_argument("--runs", type=int, default=None, help="default: the scenario's runs")
    p.add_argument("--first", type=int, default=0, help="first run index")
    p.add_argument("--workers", type=int, default=os.cpu_count() or 1)
    p.add_argument("--executor", default="local", help="local or dask://HOST:PORT")
    p.add_argument("--base-seed", type=int, default=None,
                   help="override the scenario file's seed (tuning on other draws)")
    p.add_argument("--oracle-model", action="store_true", help=ORACLE_HELP)
    p.add_argument("--save-runs", action="store_true",
                   help="keep every run's run.npz and run.json under DIR/runs/")
    p.add_argument("--no-progress", action="store_true")

    p = sub.add_parser("push-sweep", help="largest recoverable push, both directions")
    _common(p)
    p.add_argument("--iters", type=int, default=8, help="bisection steps per direction")
    p.add_argument("--start", type=float, default=None, metavar="NS",
                   help="first impulse tried (default: the ankle-strategy bound)")
    p.add_argument("--max", type=float, default=400.0, metavar="NS", dest="max_ns")
    p.add_argument("--workers", type=int, default=2)
    p.add_argument("--executor", default="local", help="local or dask://HOST:PORT")
    p.add_argument("--limit", type=Path, default=REPO / "build" / "physical_limit.json",
                   help="physical limit JSON of tools/physical_limit.py")

    p = sub.add_parser("demo", help="RIST, HVT, EDT with plots, videos and a report")
    p.add_argument("--out", type=Path, default=None, metavar="DIR",
                   help="default: build/demo/<timestamp> (build/demo/latest links to it)")
    p.add_argument("--duration", type=float, default=None, metavar="S")
    p.add_argument("--workers", type=int, default=min(3, os.cpu_count() or 1))
    p.add_argument("--no-video", action="store_true")
    p.add_argument("--fps", type=float, default=25.0)

    sub.add_parser("hil", help="HIL bench (sim_bridge.hil)", add_help=False)
    return ap


def cmd_run(a: argparse.Namespace) -> int:
    from .runner import json_dumps, make_transport, run_scenario
    scn = _scenario(a)
    tr = make_transport(a.transport, scn.controller)
    try:
        r = run_scenario(scn, a.seed, tr, a.out, plots=not a.no_plots, video=a.video,
                         seed=a.base_seed, oracle_model=a.oracle_model)
    finally:
        tr.close()
    r["transport"] = a.transport
    if a.transport == "pil":            # the board's timing, once QEMU has exited
        r["pil"] = tr.report()
        if a.out is not None:
            (a.out / "run.json").write_text(json_dumps(r, indent=2) + "\n")
    if a.out is not None:
        r["out_dir"] = str(a.out)
    print(f"{r['scenario']} run {a.seed}: success={r['success']} "
          f"settle_time_s={r['settle_time_s']} ({r['wall_s']:.2f} s wall)")
    print(json_dumps(r))
    return 0


def cmd_campaign(a: argparse.Namespace) -> int:
    from .campaign import campaign, summary_table
    from .runner import json_dumps
    if not _executor_ok(a.executor):
        return _fail(f"--executor must be 'local' or 'dask://HOST:PORT', not {a.executor!r}")
    scn = _scenario(a)
    if a.base_seed is not None:
        scn = dataclasses.replace(scn, seed=a.base_seed)
    runs = scn.runs if a.runs is None else a.runs
    if runs < 1 or a.workers < 1 or a.first < 0:
        return _fail("--runs and --workers must be >= 1, --first >= 0")
    if a.oracle_model:
        from .runner import oracle_refusal
        if a.transport != "inproc":
            return _fail("--oracle-model needs --transport inproc (the firmware's model is "
                         "built in)")
        why = oracle_refusal(scn.draw(a.first).plant)
        if why:
            return _fail(why)
    summary, _ = campaign(scn, runs, workers=a.workers, executor=a.executor,
                          transport=a.transport, out_dir=a.out, save_runs=a.save_runs,
                          progress=not a.no_progress, first=a.first,
                          oracle_model=a.oracle_model)
    print(summary_table(summary["scenario"], summary, summary["wall_s"]))
    print(json_dumps(summary))
    return 0


def cmd_push_sweep(a: argparse.Namespace) -> int:
    from .campaign import push_sweep, push_table
    from .runner import json_dumps
    if not _executor_ok(a.executor):
        return _fail(f"--executor must be 'local' or 'dask://HOST:PORT', not {a.executor!r}")
    scn = _scenario(a)
    if a.iters < 0:
        return _fail("--iters must be >= 0")
    s = push_sweep(scn, iters=a.iters, start_ns=a.start, max_ns=a.max_ns, workers=a.workers,
                   executor=a.executor, transport=a.transport, limit_path=a.limit,
                   out_dir=a.out)
    print(push_table(s))
    print(json_dumps(s))
    return 0


def cmd_demo(a: argparse.Namespace) -> int:
    from .report import demo
    return demo(out=a.out, duration=a.duration, workers=a.workers, video=not a.no_video,
                fps=a.fps)


def cmd_hil(argv: list[str]) -> int:
    if importlib.util.find_spec("sim_bridge.hil") is None:
        return _fail("the HIL bench (sim_bridge.hil) is not installed in this tree; "
                     "`python -m sim_bridge run --transport inproc` runs without it")
    hil = importlib.import_module("sim_bridge.hil.cli")
    rc = hil.main(argv)
    return int(rc or 0)


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv and argv[0] == "hil":              # its own argument parser
        return cmd_hil(argv[1:])
    a = _parser().parse_args(argv)
    from .campaign import ExecutorUnavailable
    from .runner import TransportUnavailable
    try:
        return {"run": cmd_run, "campaign": cmd_campaign, "push-sweep": cmd_push_sweep,
                "demo": cmd_demo}[a.cmd](a)
    except ScenarioError as e:
        return _fail(f"scenario refused: {e}")
    except FileNotFoundError as e:
        return _fail(str(e))
    except (TransportUnavailable, ExecutorUnavailable) as e:
        return _fail(str(e))


if __name__ == "__main__":
    sys.exit(main())
