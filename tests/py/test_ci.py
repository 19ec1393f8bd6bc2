"""CI runs `.ci/run` on a fresh clone of main. These checks fail if that script is not in
the repository (an ignore pattern once hid it: `*.ci` matched the `.ci/` folder), is not
executable as tracked, or does not call the README's test command."""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

REPO = Path(__file__).resolve().parents[2]


def _git(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(["git", "-C", str(REPO), *args], capture_output=True, text=True,
                          timeout=60)


def test_ci_run_is_tracked_and_executable():
    r = _git("ls-files", "--error-unmatch", "-s", ".ci/run")
    assert r.returncode == 0, f".ci/run is not tracked by git: {r.stderr.strip()}"
    mode = r.stdout.split()[0]
    assert mode == "100755", f".ci/run is tracked with mode {mode}, not executable (100755)"


def test_ci_run_is_not_ignored():
    r = _git("check-ignore", "-v", "--no-index", ".ci/run")
    assert r.returncode == 1, f".ci/run matches an ignore rule: {r.stdout.strip()}"


def test_ci_run_calls_make_test():
    text = (REPO / ".ci" / "run").read_text()
    body = [ln for ln in text.splitlines() if not ln.lstrip().startswith("#")]
    assert any(re.search(r"(^|\s)make\s+test(\s|$)", ln) for ln in body), \
        ".ci/run does not call `make test`"
    assert "set -e" in text, ".ci/run must stop (non-zero) on the first failure"
    readme = (REPO / "README.md").read_text()
    assert "make test" in readme.split("\n## ")[0], "README no longer opens with make test"
