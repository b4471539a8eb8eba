"""SITL instance N: its ports and MAVLink system id, as PX4's ``px4 -i N`` numbers them.

=====================  ============  ==============================================
what                   instance N    who binds it
=====================  ============  ==============================================
simulator port (HIL)   4560 + N      the vehicle (``sim serve``, ``udpin``)
API port               14540 + N     the API client (MAVSDK, ``gcs fly``), ``udpin``
ground-station port    14550         every instance sends there (QGC, MAVProxy)
MAV_SYS_ID             N + 1         the autopilot, in every message it sends
=====================  ============  ==============================================

The autopilot binds nothing of these: it sends (``udpout``) from an ephemeral
port to the simulator port and to both ground ports, and answers whoever
talks to it there. So instances differ in the ports the vehicle and API
clients bind, and a ground station on 14550 sees one vehicle per system id.
"""

from __future__ import annotations

__all__ = ["GCS_PORT", "MAX_INSTANCE", "api_port", "sim_port", "system_id"]

SIM_PORT_BASE = 4560
API_PORT_BASE = 14540
GCS_PORT = 14550
#: instances 0-9: the API ports 14540-14549 stay below the ground-station port
MAX_INSTANCE = 9


def _checked(n: int) -> int:
    if not 0 <= n <= MAX_INSTANCE:
        raise ValueError(f"instance {n} is out of range 0-{MAX_INSTANCE}")
    return n


def sim_port(n: int) -> int:
    """UDP port the vehicle of instance ``n`` listens on (4560 + n)."""
    return SIM_PORT_BASE + _checked(n)


def api_port(n: int) -> int:
    """UDP port an API client of instance ``n`` listens on (14540 + n)."""
    return API_PORT_BASE + _checked(n)


def system_id(n: int) -> int:
    """MAV_SYS_ID of instance ``n``'s autopilot (n + 1)."""
    return _checked(n) + 1
