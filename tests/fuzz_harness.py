"""The autopilot's ground-station input, in process, for fuzzing (Hypothesis and atheris).

The node and sockets ``autopilot serve`` runs (:class:`AutopilotNode` behind
:class:`Ports`, one link bound to ``udpin:127.0.0.1:0``), fed datagrams over
UDP from a client socket, pumped once per batch; a probe (PARAM_REQUEST_READ
of index 0) checks it still answers. Only the vehicle is missing: the node
reports a fixed state (5 m up, level) instead of a control step's.
"""

from __future__ import annotations

import math
import os
import socket
import time
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import numpy as np  # noqa: E402

from autopilot.flight.modes import Mode  # noqa: E402
from autopilot.link.gcs import Checks, Snapshot, Supervision  # noqa: E402
from autopilot.node import AutopilotNode, AutopilotOptions  # noqa: E402
from autopilot.serve import Ports  # noqa: E402
from autopilot.supervisor import Law, Variant  # noqa: E402
from mavcontract.presets import get_preset  # noqa: E402
from mavcontract.udp import mavlink as M  # noqa: E402

__all__ = ["INBOUND", "M", "Harness", "accepted_mission_is_valid"]

#: the message types the link acts on (the fuzzers also send every other type)
INBOUND = [
    "COMMAND_LONG", "COMMAND_INT", "PARAM_REQUEST_LIST", "PARAM_REQUEST_READ", "PARAM_SET",
    "MISSION_COUNT", "MISSION_ITEM_INT", "MISSION_ITEM", "MISSION_REQUEST_LIST",
    "MISSION_REQUEST_INT", "MISSION_REQUEST", "MISSION_CLEAR_ALL", "MISSION_SET_CURRENT",
    "MISSION_ACK", "SET_MODE", "TIMESYNC", "PING", "HEARTBEAT",
]  # fmt: skip
SUPPORTED_COMMANDS = {16, 19, 20, 21, 22, 93, 177, 178, 187, 400}  # issue 17 added 4
NAV_COMMANDS = {16, 19, 21, 22}


_STATE = np.zeros(13)
_STATE[2], _STATE[9] = -5.0, 1.0  # 5 m up, level (quaternion x, y, z, w)
_SNAPSHOT = Snapshot(t=1.0, armed=False, flying=False, done=False, state=_STATE, aligned=True,
                     p=0.0, psi=0.0, law=Law.EULER, tier=0, gps_fix=3, satellites=10,
                     mode=Mode.STANDBY,
                     checks_of=lambda: Checks(True, {"gps": 0.1}, False))  # fmt: skip


class _Node(AutopilotNode):
    """The autopilot node reporting a fixed state: streams and REQUEST_MESSAGE answer."""

    def snapshot(self) -> Snapshot:
        return _SNAPSHOT

    def supervision(self) -> Supervision:
        s = _SNAPSHOT
        return Supervision(s.t, s.p, s.psi, s.t_flight)


class Harness:
    """One autopilot node on one link, and one client socket (system 255, component 190)."""

    def __init__(self) -> None:
        opts = AutopilotOptions(get_preset("paper"), Variant.DUAL, None,
                                gcs=["udpin:127.0.0.1:0"])  # fmt: skip
        self.node = _Node(opts, echo=lambda _text: None)
        self.ports = Ports(None, opts.gcs)
        self.link = self.node.gcs
        self.ep = self.ports.gcs[0]
        self.address = self.ep.local_address
        self.client = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.client.bind(("127.0.0.1", 0))
        self.client.settimeout(1.0)
        self.mav = M.MAVLink(None, srcSystem=255, srcComponent=190)
        self.parser = M.MAVLink(None)
        self.parser.robust_parsing = True
        self.frames = 0  # datagrams sent to the link
        self.pump()
        self.drain()

    def close(self) -> None:
        self.ports.close()
        self.client.close()

    def pump(self) -> None:
        """What ``autopilot serve`` does in one pass: read (at most a batch), answer, tick."""
        for link, sender, msgs in self.ports.wait(0.0):
            for m in msgs:
                self.ports.send(self.node.on_gcs(m, (link, sender), time.monotonic()),
                                (link, sender))  # fmt: skip
        self.ports.send(self.node.tick(time.monotonic()))

    def feed(self, datagrams: list[bytes]) -> None:
        """Send each datagram to the link, then let it handle them (one poll per 50)."""
        for i, data in enumerate(datagrams):
            self.client.sendto(data, self.address)
            self.frames += 1
            if i % 50 == 49:
                self.pump()
        self.pump()
        self.drain()

    def drain(self) -> None:
        """Throw away whatever the link answered (so the socket buffer never fills)."""
        self.client.setblocking(False)
        try:
            while True:
                self.client.recvfrom(65535)
        except BlockingIOError:
            pass
        finally:
            self.client.settimeout(1.0)

    def pack(self, msg: Any) -> bytes:
        return bytes(msg.pack(self.mav))

    def still_answers(self) -> bool:
        """A PARAM_REQUEST_READ of index 0 gets its PARAM_VALUE back."""
        for _ in range(3):  # UDP on loopback does not lose, but be fair to a busy machine
            self.client.sendto(self.pack(M.MAVLink_param_request_read_message(1, 1, b"", 0)),
                               self.address)  # fmt: skip
            self.pump()
            try:
                while True:
                    data = self.client.recvfrom(65535)[0]
                    for m in self.parser.parse_buffer(data) or []:
                        if m.get_type() == "PARAM_VALUE" and m.param_index == 0:
                            return True
            except TimeoutError:
                continue
        return False


def accepted_mission_is_valid(items: list[Any]) -> str | None:
    """None if every item of a mission the link accepted can be flown, else what is wrong.

    Written apart from ``autopilot.flight.mission.validate`` so the check does not
    just repeat it: supported commands, global frames for navigation, finite
    coordinates on the globe, finite altitudes, hold and delay times, speeds in
    (0, 30], jumps onto another item with a whole repeat count.
    """
    for it in items:
        if it.command not in SUPPORTED_COMMANDS:
            return f"item {it.seq}: command {it.command}"
        if it.command in NAV_COMMANDS:
            if it.frame not in (0, 3, 5, 6):
                return f"item {it.seq}: frame {it.frame}"
            if abs(it.x) > 90e7 or abs(it.y) > 180e7:
                return f"item {it.seq}: position {it.x}, {it.y} off the globe"
            if not math.isfinite(it.z):
                return f"item {it.seq}: altitude {it.z}"
        if it.command in (16, 19) and not math.isfinite(it.params[0]):
            return f"item {it.seq}: hold time {it.params[0]}"
        if it.command == 178 and not (math.isfinite(it.params[1]) and 0 < it.params[1] <= 30):
            return f"item {it.seq}: speed {it.params[1]}"
        if it.command == 93 and not (math.isfinite(it.params[0]) and it.params[0] >= 0):
            return f"item {it.seq}: delay {it.params[0]}"
        target, repeat = it.params[0], it.params[1]
        if it.command == 177 and not (
            math.isfinite(target) and target == int(target) and 0 <= target < len(items)
            and target != it.seq and math.isfinite(repeat) and repeat == int(repeat) >= 0
        ):  # fmt: skip
            return f"item {it.seq}: jump to {target} x{repeat}"
    return None
