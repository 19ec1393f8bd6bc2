"""Child processes of the bench die with it. Imports nothing of the package."""
from __future__ import annotations

import ctypes
import signal

_PR_SET_PDEATHSIG = 1          # linux/prctl.h
# Looked up here, in the parent: the child between fork and exec should not load anything.
_prctl = ctypes.CDLL(None, use_errno=True).prctl


def die_with_parent() -> None:
    """preexec_fn of a child: the kernel sends it SIGTERM when the bench dies, however (a
    test that kills the bench on a timeout must not leave bc_fw or the logger running)."""
    _prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM))
