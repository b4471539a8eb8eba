"""PX4's flight-mode numbers, as HEARTBEAT ``custom_mode`` carries them.

The vehicle identifies as MAV_AUTOPILOT_PX4 (12), so ground stations
(QGroundControl, MAVSDK, MAVProxy) decode ``custom_mode`` the PX4 way:
``main_mode << 16 | sub_mode << 24``, with ``base_mode`` CUSTOM_MODE_ENABLED
(1) set. Main modes: MANUAL 1, ALTCTL 2, POSCTL 3, AUTO 4, ACRO 5, OFFBOARD 6,
STABILIZED 7; AUTO sub modes: READY 1, TAKEOFF 2, LOITER 3, MISSION 4, RTL 5,
LAND 6; OFFBOARD has no sub mode (0). A mode change is DO_SET_MODE (176) or
SET_MODE (11) with the same numbers (param2 main, param3 sub).
"""

from __future__ import annotations

__all__ = [
    "AUTO",
    "MODES",
    "OFFBOARD",
    "PX4Mode",
    "decode_custom_mode",
    "encode_custom_mode",
    "mode_name",
]

PX4Mode = tuple[int, int]  # (main mode, sub mode)

AUTO = 4
OFFBOARD = 6
#: PX4 mode names (MAVProxy's and QGC's spelling) -> (main, sub)
MODES: dict[str, PX4Mode] = {
    "READY": (AUTO, 1),
    "TAKEOFF": (AUTO, 2),
    "LOITER": (AUTO, 3),
    "MISSION": (AUTO, 4),
    "RTL": (AUTO, 5),
    "LAND": (AUTO, 6),
    "OFFBOARD": (OFFBOARD, 0),
}


def encode_custom_mode(mode: PX4Mode) -> int:
    """HEARTBEAT ``custom_mode`` of a (main, sub) PX4 mode."""
    main, sub = mode
    return (main & 0xFF) << 16 | (sub & 0xFF) << 24


def decode_custom_mode(custom_mode: int) -> PX4Mode:
    """(main, sub) of a HEARTBEAT ``custom_mode``."""
    return (custom_mode >> 16) & 0xFF, (custom_mode >> 24) & 0xFF


def mode_name(mode: PX4Mode) -> str | None:
    """The PX4 name of (main, sub), or None if it is none of :data:`MODES`."""
    for name, value in MODES.items():
        if value == mode:
            return name
    return None
