#!/usr/bin/env python3
"""Static proof of the core's embedded rules (STYLEGUIDE "Core"), from its object files.

    tools/check_core_objects.py OBJDIR [OBJDIR ...]

Each OBJDIR holds the per-object build of the core (`make core`: *.o with the -fstack-usage
*.su and -fcallgraph-info=su *.ci files beside them). Checked, per directory:

- symbols (nm): no heap (malloc, calloc, realloc, free, ...), no stdio (printf, puts,
  FILE streams, fopen, fwrite, ...), no process exit (exit, abort, _exit, assert), and
  every undefined symbol either defined by another core object or in a short allow-list
  (libm, mem*, the compiler's stack protector);
- no VLA or alloca: no function with unbounded "dynamic" stack in the .su files, and the
  core sources (found from the .ci graph titles) recompiled with -Werror=vla;
- no recursion: the call graph of all the .ci files of the directory has no cycle (self
  edges included) and no indirect call (which would make that unprovable).

Prints each function's stack usage and the worst static stack depth of the controller's
entry points (bc_ctrl_step first); exits 1 naming every violation.
"""
from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]

FORBIDDEN = {
    "heap": {"malloc", "calloc", "realloc", "free", "reallocarray", "aligned_alloc",
             "posix_memalign", "memalign", "valloc", "pvalloc", "alloca", "__libc_malloc",
             "strdup", "strndup", "_malloc_r", "_calloc_r", "_realloc_r", "_free_r",
             "sbrk", "_sbrk", "brk", "mmap"},
    "stdio": {"printf", "fprintf", "sprintf", "snprintf", "vprintf", "vfprintf", "vsprintf",
              "vsnprintf", "dprintf", "puts", "fputs", "putchar", "fputc", "putc", "getchar",
              "getc", "fgetc", "fgets", "gets", "scanf", "fscanf", "sscanf", "vscanf",
              "fopen", "fdopen", "freopen", "fclose", "fread", "fwrite", "fflush", "fseek",
              "ftell", "rewind", "perror", "setvbuf", "setbuf", "stdin", "stdout", "stderr",
              "_impure_ptr", "iprintf", "siprintf", "write", "read", "open", "close"},
    "exit": {"exit", "_exit", "_Exit", "abort", "atexit", "quick_exit", "at_quick_exit",
             "__assert_fail", "__assert_func", "__assert", "longjmp", "setjmp", "raise",
             "signal"},
}
# glibc's fortified and internal stdio names (__printf_chk, _IO_putc, ...).
STDIO_RE = re.compile(r"^(_IO_\w+|__\w*printf\w*_chk|__\w*(puts|scanf|fread|fwrite)\w*|__isoc99_\w+)$")
LIBM_BASE = ("sqrt", "cbrt", "hypot", "exp", "exp2", "expm1", "log", "log2", "log10", "log1p",
             "pow", "sin", "cos", "tan", "asin", "acos", "atan", "atan2", "sinh", "cosh",
             "tanh", "asinh", "acosh", "atanh", "sincos", "fabs", "floor", "ceil", "round",
             "lround", "trunc", "fmod", "fmin", "fmax", "copysign", "ldexp", "frexp", "modf",
             "nan", "rint", "lrint", "nearbyint", "remainder", "scalbn")
ALLOWED_EXTERNAL = ({b for b in LIBM_BASE} | {b + "f" for b in LIBM_BASE}
                    | {"memcpy", "memset", "memmove", "memcmp", "__stack_chk_fail",
                       "__stack_chk_guard"})
ENTRY_POINTS = ("bc_ctrl_step", "bc_ctrl_fast_step", "bc_ctrl_mpc_step", "bc_ctrl_no_input",
                "bc_ctrl_init")
CI_NODE = re.compile(r'node:\s*\{\s*title:\s*"([^"]*)"\s*label:\s*"([^"]*)"(.*?)\}\s*$')
CI_EDGE = re.compile(r'edge:\s*\{\s*sourcename:\s*"([^"]*)"\s*targetname:\s*"([^"]*)"')
CI_GRAPH = re.compile(r'graph:\s*\{\s*title:\s*"([^"]*)"')
STACK_LABEL = re.compile(r"\\n(\d+) bytes \(([^)]*)\)")


@dataclass
class Func:
    title: str          # call-graph key: name, or "file:name" for a static function
    name: str
    where: str          # file:line:col
    stack: int | None   # bytes, None for an external (not defined in these objects)
    qual: str = ""      # static / dynamic / dynamic,bounded
    obj: str = ""


@dataclass
class Report:
    violations: list[str] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)

    def bad(self, msg: str) -> None:
        self.violations.append(msg)


def nm_symbols(obj: Path, nm: str) -> tuple[set[str], set[str]]:
    """(undefined, defined) symbol names of one object."""
    out = subprocess.run([nm, "-P", str(obj)], capture_output=True, text=True, check=True).stdout
    und, dfn = set(), set()
    for line in out.splitlines():
        parts = line.split()
        if len(parts) < 2:
            continue
        name, kind = parts[0], parts[1]
        name = name.split("@")[0]  # versioned glibc names: printf@GLIBC_2.2.5
        (und if kind in ("U", "w", "v") else dfn).add(name)
    return und, dfn


def forbidden_reason(name: str) -> str | None:
    for reason, names in FORBIDDEN.items():
        if name in names:
            return reason
    if STDIO_RE.match(name):
        return "stdio"
    return None


def check_symbols(objs: list[Path], nm: str, rep: Report) -> None:
    undefined: dict[str, set[str]] = {}
    defined: set[str] = set()
    for o in objs:
        und, dfn = nm_symbols(o, nm)
        for s in und:
            undefined.setdefault(s, set()).add(o.name)
        defined |= dfn
        for s in dfn:
            why = forbidden_reason(s)
            if why:
                rep.bad(f"{o.name}: defines forbidden {why} symbol '{s}'")
    for s in sorted(undefined):
        users = ", ".join(sorted(undefined[s]))
        why = forbidden_reason(s)
        if why:
            rep.bad(f"{users}: uses forbidden {why} symbol '{s}'")
        elif s not in defined and s not in ALLOWED_EXTERNAL:
            rep.bad(f"{users}: uses '{s}', neither a core function nor allowed (libm, mem*)")
    ext = sorted(s for s in undefined if s not in defined)
    rep.notes.append("external symbols: " + (", ".join(ext) if ext else "none"))


def parse_ci(ci: Path) -> tuple[str, dict[str, Func], list[tuple[str, str, str]]]:
    """(source file, nodes, edges (src, dst, call site)) of one -fcallgraph-info file."""
    src, nodes, edges = "", {}, []
    for line in ci.read_text().splitlines():
        m = CI_GRAPH.match(line)
        if m:
            src = m.group(1)
            continue
        m = CI_NODE.match(line)
        if m:
            title, label = m.group(1), m.group(2)
            parts = label.split("\\n")
            st = STACK_LABEL.search(label)
            nodes[title] = Func(title, parts[0], parts[1] if len(parts) > 1 else "",
                                int(st.group(1)) if st else None, st.group(2) if st else "",
                                ci.with_suffix(".o").name)
            continue
        m = CI_EDGE.match(line)
        if m:
            site = re.search(r'label:\s*"([^"]*)"', line[m.end():])
            edges.append((m.group(1), m.group(2), site.group(1) if site else ""))
    return src, nodes, edges


def find_cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with a cycle (size > 1, or a self edge); iterative
    Tarjan, so this checker has no recursion limit of its own."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    on: set[str] = set()
    stack: list[str] = []
    out: list[list[str]] = []
    counter = 0
    for root in sorted(graph):
        if root in index:
            continue
        work = [(root, iter(sorted(graph.get(root, ()))))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            nxt = next(it, None)
            if nxt is not None:
                if nxt not in index:
                    index[nxt] = low[nxt] = counter
                    counter += 1
                    stack.append(nxt)
                    on.add(nxt)
                    work.append((nxt, iter(sorted(graph.get(nxt, ())))))
                elif nxt in on:
                    low[v] = min(low[v], index[nxt])
                continue
            work.pop()
            if work:
                low[work[-1][0]] = min(low[work[-1][0]], low[v])
            if low[v] == index[v]:
                comp = []
                while True:
                    w = stack.pop()
                    on.discard(w)
                    comp.append(w)
                    if w == v:
                        break
                if len(comp) > 1 or v in graph.get(v, ()):
                    out.append(sorted(comp))
    return out


def worst_depth(graph: dict[str, set[str]], funcs: dict[str, Func], root: str
                ) -> tuple[int, list[str]]:
    """Largest sum of frame sizes along a call path from root (graph must be acyclic).
    External callees (libm, mem*) count 0 bytes: their frames are not in these objects."""
    memo: dict[str, tuple[int, list[str]]] = {}
    order: list[tuple[str, bool]] = [(root, False)]
    while order:
        v, done = order.pop()
        if v in memo:
            continue
        kids = sorted(graph.get(v, ()))
        if not done:
            order.append((v, True))
            order.extend((k, False) for k in kids if k not in memo)
            continue
        own = funcs[v].stack or 0 if v in funcs else 0
        best: tuple[int, list[str]] = (0, [])
        for k in kids:
            if memo[k][0] > best[0] or not best[1]:
                best = memo[k]
        memo[v] = (own + best[0], [v] + best[1])
    return memo[root]


def check_callgraph(objdir: Path, rep: Report, verbose: bool) -> list[str]:
    funcs: dict[str, Func] = {}
    graph: dict[str, set[str]] = {}
    sources: list[str] = []
    cis = sorted(objdir.glob("*.ci"))
    if not cis:
        rep.bad(f"{objdir}: no .ci files (build with -fcallgraph-info=su)")
        return sources
    for ci in cis:
        src, nodes, edges = parse_ci(ci)
        if src:
            sources.append(src)
        for t, f in nodes.items():
            if f.stack is not None or t not in funcs:
                funcs[t] = f
        for a, b, site in edges:
            graph.setdefault(a, set()).add(b)
            graph.setdefault(b, set())
            if "indirect" in b:
                rep.bad(f"{a} ({site}): indirect call, recursion cannot be ruled out")
    for comp in find_cycles(graph):
        names = " -> ".join(funcs[c].name if c in funcs else c for c in comp)
        kind = "self-recursion" if len(comp) == 1 else "mutual recursion"
        rep.bad(f"{kind}: {names} (at {funcs[comp[0]].where if comp[0] in funcs else '?'})")
    # Stack usage (.su), and VLA/alloca as unbounded dynamic frames.
    for su in sorted(objdir.glob("*.su")):
        for line in su.read_text().splitlines():
            parts = line.split("\t")
            if len(parts) != 3:
                continue
            where, size, qual = parts
            if "dynamic" in qual and "bounded" not in qual:
                rep.bad(f"{where}: unbounded dynamic stack ({qual}): a VLA or alloca")
    defined = sorted((f for f in funcs.values() if f.stack is not None), key=lambda f: -f.stack)
    if verbose:
        rep.notes.append("stack per function (bytes):")
        rep.notes.extend(f"  {f.stack:6d}  {f.name:28s} {f.qual:16s} {f.obj}" for f in defined)
    if not rep.violations:
        for ep in ENTRY_POINTS:
            if ep in funcs and funcs[ep].stack is not None:
                depth, path = worst_depth(graph, funcs, ep)
                shown = " > ".join(funcs[p].name if p in funcs else p for p in path)
                rep.notes.append(f"worst static stack depth of {ep}: {depth} bytes "
                                 f"({shown}; external leaves counted as 0)")
    return sources


def check_vla_compile(sources: list[str], src_root: Path, cc: str, rep: Report) -> None:
    """Recompile the sources with -Werror=vla, in both precisions (no output)."""
    incs = [f"-I{src_root / d}" for d in ("firmware/core", "firmware/msg")]
    for s in sorted(set(sources)):
        p = Path(s) if Path(s).is_absolute() else src_root / s
        if not p.exists():
            rep.bad(f"{s}: source not found under {src_root} for the VLA compile check")
            continue
        for prec in ("0", "1"):
            r = subprocess.run([cc, "-std=c99", "-fsyntax-only", "-Wvla", "-Werror=vla",
                                f"-DBC_REAL_IS_FLOAT={prec}", "-DBC_P_MAX=20",
                                f"-I{p.parent}", *incs, str(p)],
                               capture_output=True, text=True)
            if r.returncode != 0:
                first = next((ln for ln in r.stderr.splitlines() if "vla" in ln.lower()),
                             r.stderr.strip().splitlines()[0] if r.stderr.strip() else "?")
                rep.bad(f"{s} (BC_REAL_IS_FLOAT={prec}): VLA compile check failed: {first}")


def check_dir(objdir: Path, args: argparse.Namespace) -> Report:
    rep = Report()
    objs = sorted(objdir.glob("*.o"))
    if not objs:
        rep.bad(f"{objdir}: no object files")
        return rep
    check_symbols(objs, args.nm, rep)
    sources = check_callgraph(objdir, rep, args.verbose)
    if not args.no_compile:
        check_vla_compile(sources, args.src_root, args.cc, rep)
    return rep


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("objdirs", nargs="+", type=Path)
    ap.add_argument("--src-root", type=Path, default=ROOT,
                    help="directory the .ci source names are relative to (the repo)")
    ap.add_argument("--cc", default=shutil.which("gcc") or "cc")
    ap.add_argument("--nm", default="nm")
    ap.add_argument("--no-compile", action="store_true", help="skip the -Werror=vla compile")
    ap.add_argument("-q", "--quiet", dest="verbose", action="store_false",
                    help="no per-function stack table")
    args = ap.parse_args(argv)
    failed = 0
    for d in args.objdirs:
        rep = check_dir(d, args)
        status = "FAIL" if rep.violations else "ok"
        print(f"== {d.name or d}: {status}")
        for n in rep.notes:
            print(f"   {n}")
        for v in rep.violations:
            print(f"   VIOLATION: {v}")
        failed += len(rep.violations)
    if failed:
        print(f"check_core_objects: {failed} violation(s)", file=sys.stderr)
        return 1
    print("check_core_objects: no heap, stdio, exit, VLA or recursion in the core objects")
    return 0


if __name__ == "__main__":
    sys.exit(main())
