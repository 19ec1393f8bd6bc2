"""Subprocess helpers shared by the HIL test files (test_hil.py, test_hil_logs.py)."""
from __future__ import annotations

import json
import subprocess
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]


def run(args: list[str], timeout: float, stdin: str | None = None
        ) -> subprocess.CompletedProcess:
    """args in the repo root, output captured; a timeout fails the test with what it printed."""
    try:
        return subprocess.run(args, capture_output=True, text=True, timeout=timeout,
                              input=stdin,
                              stdin=None if stdin is not None else subprocess.DEVNULL,
                              cwd=REPO)
    except subprocess.TimeoutExpired as e:
        pytest.fail(f"{' '.join(args)} timed out\nstdout: {e.stdout!r}\nstderr: {e.stderr!r}")


def report(p: subprocess.CompletedProcess) -> str:
    return (f"command: {' '.join(map(str, p.args))}\nexit status: {p.returncode}\n"
            f"--- stdout ---\n{p.stdout[-6000:]}\n--- stderr ---\n{p.stderr[-6000:]}")


def last_json(p: subprocess.CompletedProcess) -> dict:
    """The last stdout line that is a JSON object (the CLI's result)."""
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    pytest.fail(f"no JSON line in the output\n{report(p)}")
