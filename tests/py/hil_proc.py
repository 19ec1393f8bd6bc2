"""Subprocess helpers shared by the HIL test files (test_hil.py, test_hil_logs.py).

Every process a test starts through `run` is ended by it: the command runs in its own
process group, killed whole on a timeout and after it exits (the bench's own children
also die with it, PR_SET_PDEATHSIG). Each carries TOKEN in its environment, inherited by
everything it starts, so `leftovers()` finds any process of ours still running and the
`no_leftover_processes` fixture fails a test module that left one."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
import uuid
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
TOKEN_VAR = "TPM_HIL_TEST_TOKEN"
TOKEN = f"{TOKEN_VAR}={uuid.uuid4().hex}"


def _kill_group(pgid: int, grace_s: float = 3.0) -> None:
    """SIGTERM the process group (tools/vm/vm_run.sh cleans up its VM on it), SIGKILL
    what is left after grace_s."""
    for sig, wait in ((signal.SIGTERM, grace_s), (signal.SIGKILL, 0.0)):
        try:
            os.killpg(pgid, sig)
        except ProcessLookupError:
            return
        end = time.monotonic() + wait
        while time.monotonic() < end:
            try:
                os.killpg(pgid, 0)
            except ProcessLookupError:
                return
            time.sleep(0.05)


def run(args: list[str], timeout: float, stdin: str | None = None
        ) -> subprocess.CompletedProcess:
    """args in the repo root, output captured; a timeout fails the test with what it printed."""
    env = dict(os.environ, **dict([TOKEN.split("=", 1)]))
    p = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                         stdin=subprocess.PIPE if stdin is not None else subprocess.DEVNULL,
                         cwd=REPO, env=env, start_new_session=True)
    try:
        out, err = p.communicate(input=stdin, timeout=timeout)
    except subprocess.TimeoutExpired:
        _kill_group(p.pid)
        out, err = p.communicate()
        pytest.fail(f"{' '.join(args)} timed out\nstdout: {out!r}\nstderr: {err!r}")
    finally:
        _kill_group(p.pid)          # whatever it left behind in its group
    return subprocess.CompletedProcess(args, p.returncode, out, err)


def leftovers() -> list[str]:
    """Processes still running with this session's TOKEN: "pid cmdline"."""
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit() or int(d.name) == os.getpid():
            continue
        try:
            if TOKEN.encode() in (d / "environ").read_bytes().split(b"\0"):
                cmd = (d / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
                found.append(f"{d.name} {cmd.strip()}")
        except OSError:              # gone meanwhile, or not ours to read
            continue
    return found


@pytest.fixture(scope="module", autouse=True)
def no_leftover_processes():
    """After a test module: no process it started is still running (grace 5 s, for the
    ones ending on their own), else the module fails and they are killed."""
    yield
    end = time.monotonic() + 5.0
    while (left := leftovers()) and time.monotonic() < end:
        time.sleep(0.2)
    for line in left:
        try:
            os.kill(int(line.split()[0]), signal.SIGKILL)
        except ProcessLookupError:
            pass
    assert not left, f"processes left running by the tests: {left}"


def report(p: subprocess.CompletedProcess) -> str:
    return (f"command: {' '.join(map(str, p.args))}\nexit status: {p.returncode}\n"
            f"--- stdout ---\n{p.stdout[-6000:]}\n--- stderr ---\n{p.stderr[-6000:]}")


def last_json(p: subprocess.CompletedProcess) -> dict:
    """The last stdout line that is a JSON object (the CLI's result)."""
    for line in reversed(p.stdout.splitlines()):
        if line.startswith("{"):
            return json.loads(line)
    pytest.fail(f"no JSON line in the output\n{report(p)}")
