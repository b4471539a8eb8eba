"""``sim serve``: the simulated vehicle as a process that speaks PX4's HIL messages.

A thin runner around :class:`sim.hil.VehicleCore` (the lockstep, physics
and messages, documented there): it binds the vehicle's UDP port (at once,
so a port in use fails before anything is compiled), then waits on the
socket with ``select`` until a datagram comes or the core's next wake-up is
due, hands over what came, and sends what the core returns. No polling, no
sleeps: at ``--speed max`` it only ever waits for the autopilot.
"""

from __future__ import annotations

import select
import sys
import time
from collections.abc import Callable
from pathlib import Path

from mavcontract.process import (
    install_signal_stop,
    pin_to_cpu,
    say_if_compiling,
    start_up_ends,
    wakers,
)
from mavcontract.udp import Endpoint
from sim.hil import COMPONENT_ID, ServeOptions, VehicleCore

__all__ = ["serve"]

SYSTEM_ID = 1
MAX_WAIT_S = 0.5  # the longest select: how soon a stop() that is only a flag is seen


def _say(text: str) -> None:
    print(f"sim: {text}", flush=True)


def _loaded(package: str) -> list[Path]:
    """The source files of the modules of ``package`` imported so far."""
    files = (getattr(module, "__file__", None) for name, module in list(sys.modules.items())
             if name.split(".")[0] == package)  # fmt: skip
    return sorted(Path(f) for f in files if f)


def serve(opts: ServeOptions, stop: Callable[[], bool] = lambda: False) -> int:
    """Run the vehicle until ``duration_s`` of simulation time, loss, or a signal.

    Returns the process exit code: 0 done (or stopped), 3 autopilot gone for ``give_up_s``.
    Raises :class:`mavcontract.udp.PortInUse` if the port is bound already.
    """
    link = Endpoint(opts.connect, SYSTEM_ID, COMPONENT_ID)
    core = None
    try:
        # the kernels of the modules this process loaded (not sim.stretch: in process only)
        say_if_compiling(_say, *_loaded("sim"))
        core = VehicleCore(opts)  # loads (or compiles) the kernels
        note = pin_to_cpu(opts.cpu)  # after the start-up, which may use every CPU
        start_up_ends()
        if note:
            _say(note)
        host, port = link.local_address
        speed = f"{opts.speed:g}".replace("inf", "max")
        _say(f"vehicle on {link.kind}:{host}:{port}, scenario {opts.scenario}, seed {opts.seed}, "
             f"speed {speed}; waiting for the autopilot")  # fmt: skip
        # descriptors, not objects (select would call each one's fileno() each time);
        # a signal wakes the select at once
        watched = [link.fd, *(w.fileno() for w in wakers(stop))]
        while core.exit_code is None and not stop():
            wait = min(MAX_WAIT_S, max(0.0, core.wake_at - time.monotonic()))
            out = []
            if link.fd in select.select(watched, [], [], wait)[0]:
                # one datagram a wake-up (the autopilot sends one a step): reading on
                # until the socket is empty would cost a system call each step
                for msg in link.recv_waiting() or ():
                    out += core.receive(msg, time.monotonic())
            out += core.tick(time.monotonic())
            if out:
                link.send_many(out)
            for line in core.lines:
                _say(line)
            core.lines.clear()
    finally:
        if core is not None and opts.log_path is not None:
            core.log.save(opts.log_path)
        link.close()
    return core.exit_code or 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(serve(ServeOptions(), install_signal_stop()))
