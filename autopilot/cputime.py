"""CPU accounting of the compiled work: one definition whichever path runs it.

A *meter* is an int64 array (:func:`new_meter`): two slots of scratch for the clock
and the nanoseconds counted so far (``meter[M_NS]``). The compiled functions that do
a component's work each step (the supervisor's indices and decision, the laws and
mixer, the filter's prediction) are called through ``*_timed`` wrappers that add
their own duration, on CLOCK_MONOTONIC read inside compiled code, to the meter the
component owns. The Python path and a compiled caller (``sim.stretch``) call the
same wrappers, so a step's count means the same whichever runs it: the compiled
work, not the interpreter's overhead around it.
"""

from __future__ import annotations

import numpy as np
from numba import njit, types

__all__ = ["M_NS", "new_meter", "now_ns"]

_clock_gettime = types.ExternalFunction("clock_gettime", types.int32(types.int32, types.voidptr))
_MONOTONIC = 1
#: the meter's slot of nanoseconds counted (0 and 1: the clock's timespec)
M_NS = 2


def new_meter() -> np.ndarray:
    """A meter at zero."""
    return np.zeros(3, dtype=np.int64)


@njit(cache=True)
def now_ns(meter: np.ndarray) -> int:  # pragma: no cover - compiled
    """CLOCK_MONOTONIC [ns], read into the meter's scratch slots."""
    _clock_gettime(_MONOTONIC, meter.ctypes)  # type: ignore[call-overload]
    return meter[0] * 1000000000 + meter[1]
