"""HIL bench (SPEC 8): the MuJoCo host plays the robot for the firmware host process
`bc_fw`, over LCM or SocketCAN. `python -m sim_bridge hil ...` runs sim_bridge.hil.cli.

Modules, each importing only those above it (tests/py/test_packaging.py checks that the
imports have no cycle):

    options        HilOptions, Faults (dataclasses)
    proc           die_with_parent: children of the bench die with it (PR_SET_PDEATHSIG)
    clock          WallClock, RtScheduling, no_gc_pauses, realtime_premise, percentiles
    faults         FaultInjector, MotorHold                        (options)
    firmware       FirmwareProcess, FirmwareHost: the bc_fw child  (options, proc)
    lcm_types      the lcm-gen `tpm` types, BenchRecord
    lcm_logger     the LCM log writer of --lcm-log                 (proc)
    lcm_transport  LcmTransport                                    (the shared modules)
    can_transport  CanTransport, the candump log, CAN bus load     (the shared modules)
    transports     make_transport(name, settings, opts): runner.make_transport's HIL half
    replay         `hil replay LOG`                                (lcm_types, runner)
    cli            the command line                                (transports, runner)
"""
