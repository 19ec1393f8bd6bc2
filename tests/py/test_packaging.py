"""Packaging and structure of sim_bridge: a non-editable install carries every subpackage
(pyproject's package discovery), and the package's imports run one way (no cycles)."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]
PKG = REPO / "sim_bridge"


def _subpackages() -> list[str]:
    """Dotted names of sim_bridge and every folder below it with an __init__.py."""
    return sorted(".".join(p.parent.relative_to(REPO).parts) for p in PKG.rglob("__init__.py")
                  if "__pycache__" not in p.parts)


def test_non_editable_install_has_every_subpackage(tmp_path: Path) -> None:
    # Build from a copy (setuptools writes build/ and *.egg-info next to the sources, and
    # the repo's build/ is make's), with this venv's setuptools: no network. Install the
    # wheel into a fresh venv without dependencies: only the file list is checked.
    src = tmp_path / "src"
    src.mkdir()
    shutil.copy(REPO / "pyproject.toml", src)
    shutil.copytree(PKG, src / "sim_bridge", ignore=shutil.ignore_patterns("__pycache__"))
    run = dict(capture_output=True, text=True, timeout=300)
    p = subprocess.run([sys.executable, "-m", "pip", "wheel", "-q", "--no-deps",
                        "--no-build-isolation", "--no-index", "-w", str(tmp_path / "whl"),
                        str(src)], **run)
    assert p.returncode == 0, p.stderr[-3000:]
    wheel, = (tmp_path / "whl").glob("sim_bridge-*.whl")
    venv = tmp_path / "venv"
    p = subprocess.run([sys.executable, "-m", "venv", str(venv)], **run)
    assert p.returncode == 0, p.stderr[-3000:]
    py = venv / "bin" / "python"
    p = subprocess.run([str(py), "-m", "pip", "install", "-q", "--no-deps", "--no-index",
                        str(wheel)], **run)
    assert p.returncode == 0, p.stderr[-3000:]
    want = _subpackages()
    assert "sim_bridge.baselines" in want and len(want) >= 2
    # find_spec locates a subpackage without running it (its imports need numpy etc.).
    code = ("import importlib.util, sys\n"
            "for n in sys.argv[1:]:\n"
            "    s = importlib.util.find_spec(n)\n"
            "    print(n, None if s is None else s.origin)\n")
    p = subprocess.run([str(py), "-I", "-c", code, *want], cwd=tmp_path, **run)
    assert p.returncode == 0, p.stderr[-3000:]
    found = dict(line.split(" ", 1) for line in p.stdout.splitlines())
    missing = [n for n in want if found.get(n) == "None"]
    assert not missing, f"not in the installed wheel: {missing}"
    site = str(venv)
    assert all(found[n].startswith(site) for n in want), found


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(REPO).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_graph() -> dict[str, set[str]]:
    """module -> the sim_bridge modules it imports, at any depth in its code (a function's
    lazy import is an arrow too). `from .pkg import name` counts pkg.name when that is a
    module, else pkg."""
    import ast
    files = {_module_name(p): p for p in PKG.rglob("*.py") if "__pycache__" not in p.parts}
    graph: dict[str, set[str]] = {m: set() for m in files}
    for mod, path in files.items():
        pkg = mod if path.name == "__init__.py" else mod.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    up = pkg.split(".")
                    up = up[:len(up) - (node.level - 1)]
                    base = ".".join(up + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in files else base
                           for a in node.names]
            else:
                continue
            for t in targets:
                while t and t not in files:          # import a.b.c of a module a.b
                    t = t.rpartition(".")[0]
                if t and t != mod:
                    graph[mod].add(t)
    return graph


def _cycle(graph: dict[str, set[str]]) -> list[str] | None:
    state: dict[str, int] = {}                      # 1 on the stack, 2 done
    stack: list[str] = []

    def visit(m: str) -> list[str] | None:
        state[m] = 1
        stack.append(m)
        for n in sorted(graph[m]):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state and (c := visit(n)):
                return c
        stack.pop()
        state[m] = 2
        return None

    for m in sorted(graph):
        if m not in state and (c := visit(m)):
            return c
    return None


def test_imports_have_no_cycle() -> None:
    g = _import_graph()
    assert "sim_bridge.hil.cli" in g and "sim_bridge.runner" in g
    c = _cycle(g)
    assert c is None, "import cycle: " + " -> ".join(c)
    # The shared HIL parts import no transport, replay or command line of the package.
    upper = {"sim_bridge.hil.lcm_transport", "sim_bridge.hil.can_transport",
             "sim_bridge.hil.transports", "sim_bridge.hil.replay", "sim_bridge.hil.cli"}
    for m in ("options", "clock", "proc", "faults", "firmware", "lcm_types", "lcm_logger"):
        name = f"sim_bridge.hil.{m}"
        assert not g[name] & upper, (name, g[name] & upper)
        assert "sim_bridge.runner" not in g[name], name


def test_cycle_finder_finds_one() -> None:
    # the check above must be able to fail
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": set()}) is None
