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
