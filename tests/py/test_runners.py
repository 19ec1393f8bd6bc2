"""Tests of the isolated runners: tools/netns_run.sh (LCM multicast in a private network
namespace) and tools/vm/vm_run.sh (SocketCAN vcan0, in a QEMU VM where the host kernel has
no CAN).  pytest runs on the host and starts the runners as subprocesses; every check
prints the runner's full output when it fails.  Nothing here is skipped: a runner that
cannot run is a failure with its reason.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
NETNS_RUN = REPO / "tools" / "netns_run.sh"
VM_RUN = REPO / "tools" / "vm" / "vm_run.sh"
# The repo's interpreter by absolute path: the VM's chroot has no pyenv shims, and the repo
# is shared into the VM at the same path.
PY = str(Path(sys.executable).absolute())
LCM_URL = "udpm://239.255.76.67:7667?ttl=0"
# The first VM run downloads and unpacks the kernel package (about 70 MB) before booting.
VM_CALL_TIMEOUT_S = 1200.0
# A status the runner never produces itself, to show the guest's status is passed through.
VM_PROBE_STATUS = 42


@dataclass
class Run:
    """One finished runner call."""

    args: list[str]
    returncode: int
    stdout: str
    stderr: str

    def report(self) -> str:
        return (
            f"command: {' '.join(self.args)}\nexit status: {self.returncode}\n"
            f"--- stdout ---\n{self.stdout}\n--- stderr ---\n{self.stderr}"
        )


def run(args: list[str], timeout: float, env: dict[str, str] | None = None) -> Run:
    """Runs args, returning its status and output (a timeout is a test failure)."""
    full_env = dict(os.environ)
    full_env.update(env or {})
    try:
        p = subprocess.run(
            args, capture_output=True, text=True, timeout=timeout, env=full_env,
            stdin=subprocess.DEVNULL,
        )
    except subprocess.TimeoutExpired as e:
        pytest.fail(
            f"{' '.join(args)} did not finish within {timeout} s\n"
            f"stdout: {e.stdout!r}\nstderr: {e.stderr!r}"
        )
    return Run(args, p.returncode, p.stdout, p.stderr)


def marker(r: Run, name: str) -> str:
    """The text after 'NAME ' on the line that starts with it, or a failure."""
    for line in r.stdout.splitlines():
        if line.startswith(name + " "):
            return line[len(name) + 1:]
    pytest.fail(f"no '{name}' line in the output\n{r.report()}")


# ------------------------------------------------------------------ netns_run.sh

LCM_ROUND_TRIP = textwrap.dedent(
    """
    import json, socket, time, lcm
    # Interfaces of this process's namespace (sysfs would still show the host's).
    links = sorted(name for _, name in socket.if_nameindex())
    lc = lcm.LCM("@LCM_URL@")
    got = []
    lc.subscribe("RUNNER_TEST", lambda ch, data: got.append(data))
    t0 = time.monotonic()
    lc.publish("RUNNER_TEST", b"ping-123")
    while not got and time.monotonic() - t0 < 5.0:
        lc.handle_timeout(100)
    print("LCM_RESULT " + json.dumps({"links": links, "got": [g.decode() for g in got],
                                       "rtt_s": time.monotonic() - t0}))
    """
).replace("@LCM_URL@", LCM_URL)


def test_netns_lcm_round_trip() -> None:
    r = run([str(NETNS_RUN), PY, "-c", LCM_ROUND_TRIP], timeout=60)
    assert r.returncode == 0, r.report()
    res = json.loads(marker(r, "LCM_RESULT"))
    assert res["links"] == ["lo"], f"not a private namespace: {res['links']}\n{r.report()}"
    assert res["got"] == ["ping-123"], r.report()


def test_netns_passes_exit_status_and_route() -> None:
    r = run([str(NETNS_RUN), "sh", "-c", "ip route show table all; exit 7"], timeout=60)
    assert r.returncode == 7, r.report()
    assert "224.0.0.0/4 dev lo" in r.stdout, r.report()


def test_netns_reports_unshare_refused(tmp_path: Path) -> None:
    # A stand-in unshare that refuses, as on a machine without the privilege.
    fake = tmp_path / "unshare"
    fake.write_text("#!/bin/sh\necho 'unshare: unshare failed: Operation not permitted' >&2\n"
                    "exit 1\n")
    fake.chmod(0o755)
    r = run([str(NETNS_RUN), "true"], timeout=60,
            env={"PATH": f"{tmp_path}{os.pathsep}{os.environ.get('PATH', '')}"})
    assert r.returncode == 125, r.report()
    assert "cannot create a private network namespace" in r.stderr, r.report()
    assert "Operation not permitted" in r.stderr, r.report()


# ------------------------------------------------------------------ vm_run.sh

# Inside the VM (or the host's own netns if it has vcan): all CAN checks in one Python
# process, since each Python start costs seconds under TCG.
VM_PY = textwrap.dedent(
    """
    import json, subprocess, time
    import can, lcm

    def rx_all_vcan0() -> int:
        # Raw sockets without filters sit in the rx_all list once bound.
        with open("/proc/net/can/rcvlist_all") as f:
            return sum(1 for line in f if line.split()[:1] == ["vcan0"])

    def recv_id(bus, arb_id, timeout=10.0):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            m = bus.recv(timeout=max(0.0, end - time.monotonic()))
            if m is not None and m.arbitration_id == arb_id:
                return m
        return None

    def frame(m):
        return None if m is None else "%03X#%s" % (m.arbitration_id, m.data.hex().upper())

    res = {}
    with can.Bus(interface="socketcan", channel="vcan0") as a, \\
         can.Bus(interface="socketcan", channel="vcan0") as b:
        a.send(can.Message(arbitration_id=0x101, data=b"\\x01\\x02\\x03", is_extended_id=False))
        res["a_to_b"] = frame(recv_id(b, 0x101))
        b.send(can.Message(arbitration_id=0x102, data=b"\\x04\\x05", is_extended_id=False))
        res["b_to_a"] = frame(recv_id(a, 0x102))

        # python-can -> candump: send only once candump's socket is registered.
        n0 = rx_all_vcan0()
        p = subprocess.Popen(["candump", "-L", "-n", "1", "-T", "20000", "vcan0"],
                             stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        end = time.monotonic() + 20.0
        while rx_all_vcan0() <= n0 and p.poll() is None and time.monotonic() < end:
            time.sleep(0.01)
        a.send(can.Message(arbitration_id=0x202, data=b"\\xca\\xfe", is_extended_id=False))
        out, _ = p.communicate(timeout=30)
        res["pycan_to_candump"] = out.strip()

        # cansend -> python-can (b's socket is already bound).
        subprocess.run(["cansend", "vcan0", "303#11223344"], check=True, timeout=30)
        res["cansend_to_pycan"] = frame(recv_id(b, 0x303))

    # LCM multicast also works on the VM's lo.
    lc = lcm.LCM("@LCM_URL@")
    got = []
    lc.subscribe("VM_TEST", lambda ch, data: got.append(data.decode()))
    lc.publish("VM_TEST", b"vm-ping")
    end = time.monotonic() + 5.0
    while not got and time.monotonic() < end:
        lc.handle_timeout(100)
    res["lcm"] = got
    print("PYCAN_RESULT " + json.dumps(res), flush=True)
    """
).replace("@LCM_URL@", LCM_URL)

VM_SCRIPT = textwrap.dedent(
    """
    echo "LINKS $(ip -o link show | awk -F': ' '{print $2}' | tr '\\n' ' ')"
    echo "VCAN0 $(ip -details -oneline link show vcan0)"
    # cansend -> candump, started first and waited on until its socket is registered.
    out=$(mktemp)
    before=$(grep -c '^ *vcan0 ' /proc/net/can/rcvlist_all)
    candump -L -n 1 -T 20000 vcan0 >"$out" 2>&1 &
    cd_pid=$!
    for _ in $(seq 2000); do
      [ "$(grep -c '^ *vcan0 ' /proc/net/can/rcvlist_all)" -gt "$before" ] && break
      kill -0 $cd_pid 2>/dev/null || break
      sleep 0.01
    done
    cansend vcan0 123#DEADBEEF
    wait $cd_pid
    echo "CANDUMP_RC $?"
    echo "CANDUMP $(cat "$out")"
    "$PY" -c "$VM_PY"
    echo "PY_RC $?"
    exit $STATUS
    """
)


@pytest.fixture(scope="module")
def vm_probe() -> Run:
    """One run of all the CAN checks inside vm_run.sh (one VM boot for all tests)."""
    return run(
        [str(VM_RUN), "--env", f"PY={PY}", "--env", f"VM_PY={VM_PY}",
         "--env", f"STATUS={VM_PROBE_STATUS}", "bash", "-c", VM_SCRIPT],
        timeout=VM_CALL_TIMEOUT_S,
    )


def pycan(r: Run) -> dict:
    return json.loads(marker(r, "PYCAN_RESULT"))


def test_vm_passes_exit_status(vm_probe: Run) -> None:
    assert vm_probe.returncode == VM_PROBE_STATUS, vm_probe.report()


def test_vm_has_vcan0(vm_probe: Run) -> None:
    assert "vcan0" in marker(vm_probe, "LINKS").split(), vm_probe.report()
    line = marker(vm_probe, "VCAN0")
    assert "vcan" in line and "UP" in line, vm_probe.report()


def test_vm_cansend_to_candump(vm_probe: Run) -> None:
    assert marker(vm_probe, "CANDUMP_RC") == "0", vm_probe.report()
    assert "vcan0 123#DEADBEEF" in marker(vm_probe, "CANDUMP"), vm_probe.report()


def test_vm_python_can_both_ways(vm_probe: Run) -> None:
    res = pycan(vm_probe)
    assert res["a_to_b"] == "101#010203", vm_probe.report()
    assert res["b_to_a"] == "102#0405", vm_probe.report()


def test_vm_python_can_with_can_utils(vm_probe: Run) -> None:
    res = pycan(vm_probe)
    assert "vcan0 202#CAFE" in res["pycan_to_candump"], vm_probe.report()
    assert res["cansend_to_pycan"] == "303#11223344", vm_probe.report()


def test_vm_lcm_multicast(vm_probe: Run) -> None:
    assert pycan(vm_probe)["lcm"] == ["vm-ping"], vm_probe.report()


def test_vm_timeout_is_reported() -> None:
    # Forced into the VM, so the kill-and-report path is the one exercised everywhere.
    r = run([str(VM_RUN), "--timeout", "3", "sleep", "600"], timeout=VM_CALL_TIMEOUT_S,
            env={"VM_RUN_FORCE_VM": "1"})
    assert r.returncode == 125, r.report()
    assert "did not finish within 3 s" in r.stderr, r.report()
    assert "guest console" in r.stderr, r.report()
