"""CPU accounting of the compiled work: one definition whichever path runs it.

A *meter* is an int64 array (:func:`new_meter`): two slots of scratch for the clock,
the nanoseconds counted so far (``meter[M_NS]``) and the calls counted
(``meter[M_CALLS]``). The compiled functions that do a component's work each step
(the supervisor's indices and decision, the laws and mixer, the filter's prediction
and fusions) are called through ``*_timed`` wrappers that add their own duration, on
CLOCK_MONOTONIC read inside compiled code, to the meter the component owns
(:func:`charge`). The Python path and a compiled caller (``sim.stretch``) call the
same wrappers, so a step's count means the same whichever runs it: the compiled work,
not the interpreter's dispatch around it. Work done in Python (a custom law) is timed
around its call with :func:`charge_since` (``time.perf_counter_ns`` is CLOCK_MONOTONIC
too).
"""

from __future__ import annotations

from time import perf_counter_ns

import numpy as np
from numba import njit, types

__all__ = ["M_CALLS", "M_NS", "charge", "charge_since", "new_meter", "now_ns", "rewind"]

_clock_gettime = types.ExternalFunction("clock_gettime", types.int32(types.int32, types.voidptr))
_MONOTONIC = 1  # CLOCK_MONOTONIC on Linux
#: the meter's slots: nanoseconds counted, calls counted (0 and 1: the clock's timespec)
M_NS, M_CALLS = 2, 3


def new_meter() -> np.ndarray:
    """A meter at zero."""
    return np.zeros(4, dtype=np.int64)


@njit(cache=True)
def now_ns(meter: np.ndarray) -> int:  # pragma: no cover - compiled
    """CLOCK_MONOTONIC [ns], read into the meter's scratch slots."""
    _clock_gettime(_MONOTONIC, meter.ctypes)  # type: ignore[call-overload]
    return meter[0] * 1000000000 + meter[1]


@njit(cache=True)
def charge(meter: np.ndarray, t0: int) -> None:  # pragma: no cover - compiled
    """Count one call that started at ``t0`` [ns] (:func:`now_ns`) and ends now."""
    meter[M_NS] += now_ns(meter) - t0
    meter[M_CALLS] += 1


@njit(cache=True)
def rewind(meter: np.ndarray, ns: int, calls: int) -> None:  # pragma: no cover - compiled
    """Put the meter back to ``ns`` and ``calls``: work that will be redone (and counted)
    elsewhere."""
    meter[M_NS] = ns
    meter[M_CALLS] = calls


def charge_since(meter: np.ndarray, t0: int) -> None:
    """:func:`charge` for work in Python: ``t0`` from ``time.perf_counter_ns()``."""
    meter[M_NS] += perf_counter_ns() - t0
    meter[M_CALLS] += 1
