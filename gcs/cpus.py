"""The CPU a SITL's two processes share.

In lockstep the vehicle and the autopilot take turns: one works while the
other waits for its datagram, so the pair needs one CPU at a time. Waking a
process that sleeps on another CPU costs an inter-processor interrupt (a
VM exit in a virtual machine), and here that cost is larger than a step's
work: a T2 flight with the EKF ran 16-20x real time with the two processes
spread over both CPUs and 30-39x with both on one (2 vCPUs; see README,
Speed). So the launcher puts both on one CPU (``sim serve --cpu`` /
``autopilot serve --cpu``, applied after their start-up, which may use
every CPU).

``auto`` picks the least busy CPU now (two reads of ``/proc/stat``
``SAMPLE_S`` apart), the highest-numbered on a tie (CPU 0 takes more
interrupts); a number names one; ``any`` leaves both to the OS, as does an
OS without CPU affinity.
"""

from __future__ import annotations

import contextlib
import os
import time
from collections.abc import Callable
from pathlib import Path

__all__ = ["SAMPLE_S", "allowed_cpus", "choose_cpu", "idle_ticks", "keep_off", "sample_now"]

SAMPLE_S = 0.05
STAT = Path("/proc/stat")


def allowed_cpus() -> list[int]:
    """The CPUs this process may run on (sorted); [] where the OS does not say."""
    if not hasattr(os, "sched_getaffinity"):
        return []
    return sorted(os.sched_getaffinity(0))


def idle_ticks(text: str) -> dict[int, int]:
    """Idle plus I/O-wait ticks per CPU from ``/proc/stat`` text (lines ``cpuN ...``)."""
    out = {}
    for line in text.splitlines():
        name, *fields = line.split() or [""]
        if (name.startswith("cpu") and name[3:].isdigit() and len(fields) >= 5
                and fields[3].isdigit() and fields[4].isdigit()):  # fmt: skip
            out[int(name[3:])] = int(fields[3]) + int(fields[4])
    return out


def _read_stat() -> str:
    return STAT.read_text()


_early: tuple[float, str] | None = None  # (monotonic time, /proc/stat) from sample_now


def sample_now() -> None:
    """Read ``/proc/stat`` now, for the next ``choose_cpu("auto")`` to measure from: a
    command that has other start-up work before it starts its SITL then does not
    wait ``SAMPLE_S`` for the second read."""
    global _early
    with contextlib.suppress(OSError):
        _early = (time.monotonic(), _read_stat())


def choose_cpu(choice: str, read_stat: Callable[[], str] | None = None) -> int | None:
    """The CPU for both SITL processes, or None (the OS places them). ``choice``:
    ``auto``, ``any`` or a CPU number; ValueError if it names a CPU not allowed.
    ``read_stat``: the text of ``/proc/stat`` now (tests give their own); by default
    the file, measured from :func:`sample_now`'s read if one was taken."""
    cpus = allowed_cpus()
    if choice == "any" or not cpus:
        return None
    if choice != "auto":
        cpu = int(choice)
        if cpu not in cpus:
            raise ValueError(f"CPU {cpu} is not one this process may use ({cpus})")
        return cpu
    if len(cpus) == 1:
        return cpus[0]
    read = read_stat or _read_stat
    try:
        if read_stat is None and _early is not None:
            since, text = _early
            before, wait = idle_ticks(text), SAMPLE_S - (time.monotonic() - since)
        else:
            before, wait = idle_ticks(read()), SAMPLE_S
        time.sleep(max(0.0, wait))
        after = idle_ticks(read())
    except OSError:
        return None
    idle = {c: after.get(c, 0) - before.get(c, 0) for c in cpus}
    return max(reversed(cpus), key=lambda c: idle[c])


def keep_off(cpu: int | None) -> None:
    """Move this process (a ``gcs`` command reading the SITL's telemetry) off the CPU
    the SITL pair runs on, where another CPU is allowed: its work then never delays a
    lockstep step. Call it after the children have started (they inherit the mask)."""
    cpus = allowed_cpus()
    if cpu is None or cpu not in cpus or len(cpus) < 2:
        return
    try:  # every thread (the tlog recorder, a web view): the mask is per thread
        threads = [int(t) for t in os.listdir("/proc/self/task")]
    except OSError:
        threads = [0]
    for tid in threads:
        with contextlib.suppress(OSError):
            os.sched_setaffinity(tid, set(cpus) - {cpu})
