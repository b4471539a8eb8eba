"""A pymavlink ground station for SITL tests whose waits are bounded in autopilot time.

As PX4's MAVSDK tester does, a wait is given in simulated seconds: the clock
is the autopilot's own ``time_boot_ms`` (ATTITUDE, GLOBAL_POSITION_INT and
the other timed streams), so a test holds at any lockstep speed. Only a SITL
whose clock stops (dead, or starved for ``STALLED_WALL_S`` wall seconds) fails
a wait on the wall clock. (A cap of 6 wall seconds per simulated second failed
two waits in CI while the clock crawled at about 0.1x real time, its SITL's one
CPU shared with a busy loop and a numba compile.)

Everything heard is kept in order with the sim time it arrived at
(:attr:`Ground.log`), so a test asserts on the flight after it is flown.
"""

from __future__ import annotations

import bisect
import socket
import time
from collections.abc import Callable
from typing import Any

from pymavlink import mavutil

M = mavutil.mavlink
#: wall seconds with no new autopilot time: the SITL is gone (a slow one does not fail)
STALLED_WALL_S = 60.0


class Ground:
    """A pymavlink ground station bound on a free port; sends GCS heartbeats."""

    def __init__(self) -> None:
        self.conn = mavutil.mavlink_connection("udpin:127.0.0.1:0", source_system=255,
                                               source_component=190)  # fmt: skip
        # room for a few seconds of telemetry at a high speed-up: a test busy checking
        # must not lose a COMMAND_ACK to a full socket buffer
        self.conn.port.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 1 << 22)
        self.port = self.conn.port.getsockname()[1]
        self.t_s = 0.0  # the autopilot's time [s] (time_boot_ms of its timed streams)
        self.log: list[tuple[float, Any]] = []  # (sim time, message), everything heard
        self._kinds: dict[str, list[tuple[int, float, Any]]] = {}  # by type: (log index, t, m)
        self.texts: list[str] = []
        self.hb: Any = None
        self._next_hb = 0.0

    def close(self) -> None:
        self.conn.close()

    def pump(self, timeout: float = 0.1) -> Any:
        now = time.monotonic()
        if now >= self._next_hb:
            self.conn.mav.heartbeat_send(M.MAV_TYPE_GCS, M.MAV_AUTOPILOT_INVALID, 0, 0, 0)
            self._next_hb = now + 0.25
        m = self.conn.recv_match(blocking=True, timeout=timeout)
        if m is None:
            return None
        ms = getattr(m, "time_boot_ms", None)
        if ms is not None and m.get_srcComponent() == 1:
            self.t_s = max(self.t_s, ms / 1000.0)
        kind = m.get_type()
        self._kinds.setdefault(kind, []).append((len(self.log), self.t_s, m))
        self.log.append((self.t_s, m))
        if kind == "STATUSTEXT":
            self.texts.append(m.text)
        elif kind == "HEARTBEAT" and m.get_srcComponent() == 1:
            self.hb = m
        return m

    def until(self, cond: Callable[[], bool], sim_s: float, what: str,
              wall_min_s: float = 0.0) -> None:  # fmt: skip
        """Pump until ``cond()``; fail after ``sim_s`` of autopilot time (and at least
        ``wall_min_s`` of wall time: a HEARTBEAT comes once a wall second at any speed)."""
        start = time.monotonic()
        t0 = seen = self.t_s
        seen_wall = start
        while not cond():
            now = time.monotonic()
            patient = now - start < wall_min_s
            if self.t_s - t0 > sim_s and not patient:
                raise AssertionError(
                    f"no {what} within {sim_s:g} s of autopilot time "
                    f"(t={self.t_s:.1f} s); texts: {self.texts[-8:]}"
                )
            if self.t_s > seen:
                seen, seen_wall = self.t_s, now
            elif now - seen_wall > STALLED_WALL_S:
                raise AssertionError(
                    f"autopilot time stopped at {self.t_s:.1f} s waiting for {what}; "
                    f"texts: {self.texts[-8:]}"
                )
            self.pump()

    @property
    def armed(self) -> bool:
        return self.hb is not None and bool(self.hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)

    def sub_mode(self) -> int:
        """PX4 AUTO sub mode of the last HEARTBEAT (3 loiter, 4 mission, 5 RTL, 6 land)."""
        return -1 if self.hb is None else (self.hb.custom_mode >> 24) & 0xFF

    def command(self, cmd: int, *p: float) -> int:
        """COMMAND_LONG; its COMMAND_ACK result."""
        n = len(self.log)
        self.conn.mav.command_long_send(1, 1, cmd, 0, *(list(p) + [0.0] * (7 - len(p))))

        def acks() -> list[Any]:
            return [m for _, m in self.of("COMMAND_ACK", n) if m.command == cmd]

        self.until(lambda: bool(acks()), 5.0, f"COMMAND_ACK {cmd}")
        return int(acks()[0].result)

    def of(self, kind: str, since: int = 0) -> list[tuple[float, Any]]:
        """The (sim time, message) of every ``kind`` heard from log index ``since`` on."""
        rows = self._kinds.get(kind, [])
        first = bisect.bisect_left(rows, since, key=lambda r: r[0])
        return [(t, m) for _, t, m in rows[first:]]

    def ready(self, sim_s: float = 60.0) -> None:
        """Wait for the pre-arm bit in SYS_STATUS (estimator aligned, checks pass)."""

        def ok() -> bool:
            st = self.conn.messages.get("SYS_STATUS")
            return st is not None and bool(st.onboard_control_sensors_health
                                           & M.MAV_SYS_STATUS_PREARM_CHECK)  # fmt: skip

        self.until(ok, sim_s, "pre-arm checks passing")
