"""Stuck sensors: a reading that stays the same while the estimate says it must change.

A working GPS, barometer or magnetometer reports a new value with every
sample: its noise alone changes the last digits, and any motion of the
vehicle changes more. A frozen one (a receiver repeating its last solution,
a barometer or magnetometer whose data register no longer updates) keeps
sending the same value with new time stamps. An unchanged value alone is no
proof (a noiseless simulated sensor on a vehicle at rest repeats itself);
what proves it is the estimate, carried on by the other sensors (the IMU,
and GPS or baro for height), predicting a change of the reading the sensor
does not show. PX4 sees the same fault from two sides: its sensor
validators flag data that stays equal ("stale"), and EKF2 stops using an
aiding source whose innovations fail their checks; here both are one test,
so a stuck sensor is dropped before the filter is reset onto it.

:class:`StuckCheck` runs on one sensor: every reading ``z`` (compared bit
for bit with the first reading of the current run of equal ones) and, when
asked, the measurement the estimate predicts (GPS: position NED [m]; baro:
altitude [m]; mag: body field [gauss]). The sensor is stuck once the same
value has come for ``window_s`` sim seconds while the prediction moved by
at least ``change_min`` (the Euclidean norm, in the measurement's unit); it
is free again at the first reading that differs. No I/O.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import numpy as np

__all__ = ["StuckCheck"]


class StuckCheck:
    """Whether one sensor's readings are frozen (see the module docstring).

    Parameters
    ----------
    name : str
        How a STATUSTEXT names the sensor ("GPS", "baro", "mag").
    window_s : float
        Sim seconds of equal readings before the sensor can be declared stuck.
    change_min : float
        How far [measurement unit] the predicted reading must have moved meanwhile.
    unit : str
        The unit of ``change_min``, for the text.
    """

    def __init__(self, name: str, window_s: float, change_min: float, unit: str) -> None:
        self.name, self.window_s, self.change_min, self.unit = name, window_s, change_min, unit
        self.stuck = False
        self.since = math.nan  # sim time [s] of the first reading of the current run
        self._z: list[float] | None = None  # that reading
        self._h0: np.ndarray | None = None  # the prediction when the run was first repeated
        #: (stuck, since, text) changes not yet taken by :meth:`take`
        self.news: list[tuple[bool, float, str]] = []

    def update(self, t: float, z: np.ndarray, predicted: Callable[[], np.ndarray]) -> bool:
        """A reading ``z`` at sim time ``t`` [s]; ``predicted()`` gives the reading the
        estimate expects now (called only while readings repeat). True: the sensor is
        stuck, leave this reading out."""
        # plain floats: their == is np.array_equal's, far cheaper here
        return self.update_values(t, z.tolist(), predicted)

    def update_values(
        self, t: float, values: list[float], predicted: Callable[[], np.ndarray]
    ) -> bool:
        """:meth:`update` of a reading given as ``z.tolist()`` (its plain floats)."""
        if values != self._z:
            self._z, self.since, self._h0 = values, t, None
            if self.stuck:
                self.stuck = False
                self.news.append((False, t, f"{self.name} reading changes again"))
            return False
        if self.stuck:
            return True
        if self._h0 is None:
            self._h0 = np.array(predicted(), dtype=float)
            return False
        if t - self.since < self.window_s:
            return False
        moved = float(np.linalg.norm(np.asarray(predicted(), dtype=float) - self._h0))
        if moved < self.change_min:
            return False
        self.stuck = True
        text = (f"{self.name} stuck: same for {t - self.since:.1f} s, "
                f"expected {moved:.2g} {self.unit} change")  # fmt: skip
        self.news.append((True, self.since, text))
        return True

    def hand_over(self, size: int) -> tuple[np.ndarray, bool]:
        """What a compiled caller (``sim.stretch``) needs to take readings itself where
        :meth:`update_values` would only note them: the current run's first reading
        (size,) (NaN where there is none yet, so any reading differs) and whether the
        sensor is stuck (then it takes none). Then :meth:`took`."""
        if self._z is None:
            return np.full(size, np.nan), self.stuck
        return np.array(self._z, dtype=float), self.stuck

    def took(self, values: list[float], t: float) -> None:
        """Book the last of readings a compiled caller took, each unlike the one before
        it and the sensor not stuck: ``values`` at sim time ``t`` [s] begins a new run,
        as :meth:`update_values` leaves it."""
        self._z, self.since, self._h0 = values, t, None

    def take(self) -> list[tuple[bool, float, str]]:
        """The changes since the last call: (stuck, sim time [s] the frozen value first
        came or the reading moved again, what to say)."""
        news, self.news = self.news, []
        return news
