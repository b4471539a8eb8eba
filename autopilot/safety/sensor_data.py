"""Which aiding sensors still report: GPS fixes, baro and mag samples, by sim time.

The vehicle's HIL messages say what is new each step (HIL_GPS when there is a
fix; HIL_SENSOR's ``fields_updated`` bits for baro and mag). A sensor silent
for FS_DATA_LOSS_T sim seconds is lost: the autopilot says so once
("GPS data stopped", and "... resumed" when it is back), SYS_STATUS clears
its health bit, the pre-arm checks name it, and a GPS lost in flight is the
``gps`` failsafe (land: without a position the vehicle can only come down
where it is, as PX4 descends when it has no global position). A sensor that
reports but lies (a stuck one: the same reading while the vehicle moves) is
the estimator's to find (:mod:`autopilot.estimation.stuck`); once it is
found, :meth:`SensorData.freeze` makes it count as silent since its frozen
value first came, so it is lost with all that follows (and back at the
first reading that changes).

Times are sim seconds (lockstep: they scale with the speed-up). No I/O.
"""

from __future__ import annotations

import math

__all__ = ["KINDS", "SensorData"]

#: the sensors watched, and how a STATUSTEXT names them
KINDS = {"gps": "GPS", "baro": "baro", "mag": "mag"}


class SensorData:
    """The sim time [s] of each sensor's last sample and which are lost."""

    def __init__(self) -> None:
        self.last_t: dict[str, float] = {k: 0.0 for k in KINDS}  # 0: since the start
        self.lost: set[str] = set()
        self.frozen: set[str] = set()  # stuck: their samples bring nothing new

    def seen(self, kind: str, t: float) -> None:
        """A new sample of ``kind`` taken at sim time ``t`` [s] (unless it is stuck)."""
        if kind not in self.frozen:
            self.last_t[kind] = t

    def freeze(self, kind: str, stuck: bool, since: float) -> None:
        """``kind`` found stuck, its value unchanged since sim time ``since`` [s] (it has
        said nothing new since then), or (``stuck`` False) reading new values again."""
        if stuck:
            self.frozen.add(kind)
            self.last_t[kind] = min(self.last_t[kind], since)
        else:
            self.frozen.discard(kind)

    def silent_s(self, kind: str, t: float) -> float:
        """Sim seconds since the last sample of ``kind`` at time ``t``."""
        return max(0.0, t - self.last_t[kind])

    def update(self, t: float, limit_s: float) -> list[tuple[str, bool]]:
        """Which sensors were lost (True) or came back (False) at sim time ``t``,
        silent more than ``limit_s`` counting as lost."""
        out = []
        for kind, last in self.last_t.items():
            gone = t - last > limit_s or not math.isfinite(last)
            if gone != (kind in self.lost):
                (self.lost.add if gone else self.lost.discard)(kind)
                out.append((kind, gone))
        return out

    def missing(self) -> tuple[str, ...]:
        """The lost sensors, in :data:`KINDS` order."""
        return tuple(k for k in KINDS if k in self.lost)

    @staticmethod
    def text(kind: str, lost: bool) -> str:
        """What the autopilot says when ``kind`` is lost or back."""
        return f"{KINDS[kind]} data {'stopped' if lost else 'resumed'}"
