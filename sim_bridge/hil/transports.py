"""The HIL transports by name (sim_bridge.runner.make_transport calls this)."""
from __future__ import annotations

from ..transport import ControllerSettings
from .options import HilOptions


def make_transport(name: str, settings: ControllerSettings | None = None,
                   opts: HilOptions | None = None):
    """The "lcm" or "can" HIL transport (runner.make_transport calls this)."""
    settings = settings or ControllerSettings()
    opts = opts or HilOptions()
    if opts.timeout_ms is None:
        opts.timeout_ms = 250.0 if name == "lcm" else 2000.0
    if name == "lcm":
        from .lcm_transport import LcmTransport
        return LcmTransport(settings, opts)
    if name == "can":
        from .can_transport import CanTransport
        return CanTransport(settings, opts)
    raise ValueError(f"unknown HIL transport {name!r} (lcm or can)")


