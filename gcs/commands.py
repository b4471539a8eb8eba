"""Vehicle commands as a client: COMMAND_LONG, its COMMAND_ACK, then the outcome.

The command protocol: COMMAND_LONG is re-sent (``confirmation`` counting up)
until a COMMAND_ACK for that command comes; IN_PROGRESS acks mean wait on.
An ACCEPTED ack only says the vehicle will try (ours carries out arming and
mode changes at its next control step and reports a refusal by STATUSTEXT),
so each command also waits for its effect in the HEARTBEAT (armed flag, PX4
custom mode) or a STATUSTEXT saying it was refused.

Mode names are PX4's (``mavcontract.modes``): the AUTO sub-modes a ground
station may ask for, and HOLD, QGC's name for LOITER.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

from pymavlink import mavutil

from gcs.link import LinkError, target
from mavcontract.modes import MODES as PX4_MODES
from mavcontract.modes import decode_custom_mode
from mavcontract.modes import mode_name as px4_name

__all__ = ["MODES", "Outcome", "mode_name", "run_command"]

M = mavutil.mavlink
#: mode name a user may ask for -> (PX4 main mode, sub mode)
MODES: dict[str, tuple[int, int]] = {n: m for n, m in PX4_MODES.items() if n != "READY"}
MODES["HOLD"] = MODES["LOITER"]  # PX4's AUTO.LOITER is QGC's "Hold"
FORCE_DISARM = 21196.0  # COMPONENT_ARM_DISARM param2 magic: disarm even in flight
RESULT_WORDS = {v: e.name.removeprefix("MAV_RESULT_").lower().replace("_", " ")
                for v, e in M.enums["MAV_RESULT"].items()}  # fmt: skip


def mode_name(hb: Any) -> str:
    """The flight mode a HEARTBEAT shows, as its PX4 name (or pymavlink's for others)."""
    if hb.autopilot == M.MAV_AUTOPILOT_PX4:
        name = px4_name(decode_custom_mode(hb.custom_mode))
        if name is not None:
            return "HOLD" if name == "LOITER" else name
    return str(mavutil.mode_string_v10(hb))


def armed(hb: Any) -> bool:
    return bool(hb.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED)


@dataclass
class Outcome:
    """What a command came to: the ack in words, and whether its effect was seen."""

    ack: str
    ok: bool
    detail: str


def _send_and_ack(conn: Any, cmd: int, params: list[float], timeout_s: float) -> int:
    """Send COMMAND_LONG ``cmd`` (re-sent every second) until acked; the MAV_RESULT."""
    p = params + [0.0] * (7 - len(params))
    end = time.monotonic() + timeout_s
    confirmation = 0
    while time.monotonic() < end:
        conn.mav.command_long_send(*target(conn), cmd, confirmation, *p)
        confirmation = min(confirmation + 1, 255)
        resend = min(end, time.monotonic() + 1.0)
        while time.monotonic() < resend:
            ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.1)
            if ack is None or ack.command != cmd:
                continue
            if ack.result == M.MAV_RESULT_IN_PROGRESS:
                resend = end  # the vehicle is on it: wait for the final ack, do not resend
                continue
            return int(ack.result)
    raise LinkError(f"no COMMAND_ACK for {_cmd_name(cmd)} within {timeout_s:g} s")


def _cmd_name(cmd: int) -> str:
    entry = M.enums["MAV_CMD"].get(cmd)
    return entry.name if entry is not None else str(cmd)


def run_command(
    conn: Any,
    cmd: int,
    params: list[float],
    done: Callable[[Any], bool],
    timeout_s: float,
) -> Outcome:
    """Send ``cmd``; on ACCEPTED wait until a HEARTBEAT satisfies ``done`` or a
    STATUSTEXT says the vehicle refused."""
    result = _send_and_ack(conn, cmd, params, timeout_s)
    words = RESULT_WORDS.get(result, str(result))
    if result != M.MAV_RESULT_ACCEPTED:
        return Outcome(words, False, f"the vehicle answered {words}")
    system, component = target(conn)
    end = time.monotonic() + timeout_s
    while time.monotonic() < end:
        m = conn.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.2)
        if m is None or m.get_srcSystem() != system:
            continue
        if m.get_type() == "STATUSTEXT" and "refused" in m.text:
            return Outcome(words, False, f"the vehicle refused: {m.text}")
        if m.get_type() == "HEARTBEAT" and m.get_srcComponent() == component and done(m):
            return Outcome(words, True, _state(m))
    return Outcome(words, False, f"accepted, but no effect seen within {timeout_s:g} s")


def _state(hb: Any) -> str:
    return f"{'armed' if armed(hb) else 'disarmed'}, mode {mode_name(hb)}"


# -- the commands ------------------------------------------------------------------
def arm(conn: Any, timeout_s: float) -> Outcome:
    return run_command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, [1.0], armed, timeout_s)


def disarm(conn: Any, force: bool, timeout_s: float) -> Outcome:
    params = [0.0, FORCE_DISARM if force else 0.0]
    return run_command(conn, M.MAV_CMD_COMPONENT_ARM_DISARM, params,
                       lambda hb: not armed(hb), timeout_s)  # fmt: skip


def set_mode(conn: Any, name: str, timeout_s: float) -> Outcome:
    main, sub = MODES[name]
    base = float(M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED)
    return run_command(conn, M.MAV_CMD_DO_SET_MODE, [base, float(main), float(sub)],
                       lambda hb: _px4_mode(hb) == (main, sub), timeout_s)  # fmt: skip


def takeoff(conn: Any, timeout_s: float) -> Outcome:
    """NAV_TAKEOFF to the vehicle's takeoff altitude (param7 NaN: PX4's MIS_TAKEOFF_ALT)."""
    params = [0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan]
    return _mode_command(conn, M.MAV_CMD_NAV_TAKEOFF, params, ("TAKEOFF",), timeout_s)


def land(conn: Any, timeout_s: float) -> Outcome:
    params = [0.0, 0.0, 0.0, math.nan, math.nan, math.nan, math.nan]
    return _mode_command(conn, M.MAV_CMD_NAV_LAND, params, ("LAND",), timeout_s)


def rtl(conn: Any, timeout_s: float) -> Outcome:
    # RTL hands over to LAND once home is reached: either shows the command took
    return _mode_command(conn, M.MAV_CMD_NAV_RETURN_TO_LAUNCH, [], ("RTL", "LAND"), timeout_s)


def _mode_command(
    conn: Any, cmd: int, params: list[float], modes: tuple[str, ...], timeout_s: float
) -> Outcome:
    """A command whose effect is a mode change to one of ``modes``."""
    wanted = {MODES[n] for n in modes}
    return run_command(conn, cmd, params, lambda hb: _px4_mode(hb) in wanted, timeout_s)


def _px4_mode(hb: Any) -> tuple[int, int]:
    return decode_custom_mode(hb.custom_mode)
