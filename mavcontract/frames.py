"""MAVLink 2 frames of the lockstep's messages, packed and unpacked in one step each.

Every 10 ms step of the SITL moves a HIL_SENSOR (now and then a HIL_GPS,
HIL_STATE_QUATERNION and BATTERY_STATUS) to the autopilot and a
HIL_ACTUATOR_CONTROLS back. pymavlink's generic codec spends 30-80 us on
each of them (building the message object, packing, its stream parser,
decoding into another object): about half of a lockstep step's CPU. Here
each of these messages is a small class with the pymavlink message's field
names and methods (so code reading ``msg.time_usec``, calling
``msg.get_type()`` or ``msg.pack(mav)`` does not care which it got), and a
frame is packed or unpacked with one precompiled ``struct`` call.

Nothing of the protocol is restated: the field order, struct format, CRC
seed (``crc_extra``) and id of each message are read from pymavlink's own
generated message classes, and the checksum is fastcrc's MCRF4XX (the
backend pymavlink itself uses). Frames are MAVLink 2, unsigned, with the
payload's trailing zero bytes cut as the specification asks (a receiver
pads them back); ``tests/test_frames.py`` checks the bytes against
pymavlink's for arbitrary field values, and the decoded fields against
pymavlink's decoding. Signed links and every other message stay with
pymavlink (:class:`mavcontract.udp.Endpoint` chooses).
"""

from __future__ import annotations

import inspect
import operator
import struct
from collections import namedtuple
from typing import TYPE_CHECKING, Any, ClassVar

from fastcrc import crc16
from pymavlink.dialects.v20 import common as mavlink

__all__ = [
    "TELEMETRY",
    "BatteryStatus",
    "Encoder",
    "Frame",
    "HilActuatorControls",
    "HilGps",
    "HilSensor",
    "HilStateQuaternion",
    "pack",
    "unpack",
]

_HEADER = struct.Struct("<BBBBBBBHB")  # magic, len, incompat, compat, seq, sys, comp, id
_CRC = struct.Struct("<H")
_MAGIC = mavlink.PROTOCOL_MARKER_V2
_HEADER_LEN = 10
_mcrf4xx = crc16.mcrf4xx
_RECEIVED = ("mavlink_src_system", "mavlink_src_component", "mavlink_seq")


class Frame:
    """One message of a fast layout: a named tuple of its fields (pymavlink's names,
    declaration order, arrays as lists), then the sender's system and component ids
    and the frame's sequence number (0 until received)."""

    __slots__ = ()
    pymavlink: ClassVar[Any]  # the generated pymavlink class this mirrors
    fieldnames: ClassVar[list[str]]
    _id: ClassVar[int]
    _crc_extra: ClassVar[bytes]
    _struct: ClassVar[struct.Struct]
    _wire: ClassVar[list[tuple[int, int]]]  # (field index, array length or 0), wire order
    _to_wire: ClassVar[Any]  # fields in wire order, from the message (an itemgetter)
    _from_wire: ClassVar[Any]  # fields in declaration order, from the wire's (no arrays)

    if TYPE_CHECKING:  # the named tuple of each layout (_layout) makes these
        mavlink_src_system: int
        mavlink_src_component: int
        mavlink_seq: int

        def __init__(self, *values: Any) -> None: ...
        def __getattr__(self, name: str) -> Any: ...

    def get_type(self) -> str:
        return str(self.pymavlink.msgname)

    def get_msgId(self) -> int:  # noqa: N802 - pymavlink's spelling
        return self._id

    def get_srcSystem(self) -> int:  # noqa: N802
        return self.mavlink_src_system

    def get_srcComponent(self) -> int:  # noqa: N802
        return self.mavlink_src_component

    def get_seq(self) -> int:
        return self.mavlink_seq

    def values(self) -> list[Any]:
        return [getattr(self, n) for n in self.fieldnames]

    def to_dict(self) -> dict[str, Any]:
        named = dict(zip(self.fieldnames, self.values(), strict=True))
        return {"mavpackettype": self.get_type(), **named}

    def to_pymavlink(self) -> Any:
        """The same message as pymavlink's object (for a signed link)."""
        return self.pymavlink(*self.values())

    def pack(self, mav: Any) -> bytes:
        """The frame as pymavlink's ``msg.pack(mav)`` makes it: ``mav``'s ids and
        current sequence number, signed if ``mav`` signs (then by pymavlink)."""
        if mav.signing.sign_outgoing:
            return bytes(self.to_pymavlink().pack(mav))
        return pack(self, mav.seq, mav.srcSystem, mav.srcComponent)

    def get_msgbuf(self) -> None:
        """No frame is kept (pymavlink keeps the last one packed): pack it again."""
        return None

    def __repr__(self) -> str:
        fields = ", ".join(f"{n}={getattr(self, n)!r}" for n in self.fieldnames)
        return f"{self.get_type()} {{{fields}}}"


def _layout(pym: Any) -> type[Frame]:
    """A Frame subclass mirroring pymavlink's generated class ``pym`` (a named tuple:
    built in one call, as a step builds several)."""
    names = list(pym.fieldnames)
    params = inspect.signature(pym.__init__).parameters.values()
    extensions = [p.default for p in params if p.default is not inspect.Parameter.empty]
    fields = namedtuple(  # type: ignore[misc]  # noqa: PYI024 - the names come from pymavlink
        pym.msgname, [*names, *_RECEIVED], defaults=(*extensions, 0, 0, 0)
    )
    lengths = pym.array_lengths  # per field in wire order (a char[N] is one "Ns" item)
    chars = {n for n, t in zip(names, pym.fieldtypes, strict=True) if t == "char"}
    wire = [(names.index(n), 0 if n in chars else lengths[k])
            for k, n in enumerate(pym.ordered_fieldnames)]  # fmt: skip
    order = [i for i, _ in wire]
    flat = not any(n for _, n in wire)
    attrs = {
        "__slots__": (),
        "pymavlink": pym,
        "fieldnames": names,
        "_id": pym.id,
        "_crc_extra": bytes([pym.crc_extra]),
        "_struct": struct.Struct(pym.unpacker.format),
        "_wire": wire,
        "_to_wire": operator.itemgetter(*order),
        "_from_wire": operator.itemgetter(*[order.index(i) for i in range(len(names))])
        if flat
        else None,
        "__doc__": f"{pym.msgname} ({pym.id}), fields as pymavlink's {pym.__name__}.",
    }
    return type(pym.msgname.title().replace("_", ""), (fields, Frame), attrs)


HilSensor = _layout(mavlink.MAVLink_hil_sensor_message)
HilGps = _layout(mavlink.MAVLink_hil_gps_message)
HilStateQuaternion = _layout(mavlink.MAVLink_hil_state_quaternion_message)
HilActuatorControls = _layout(mavlink.MAVLink_hil_actuator_controls_message)
BatteryStatus = _layout(mavlink.MAVLink_battery_status_message)
_BY_ID: dict[int, type[Frame]] = {
    c._id: c for c in (HilSensor, HilGps, HilStateQuaternion, HilActuatorControls, BatteryStatus)
}
#: the streams a ground station gets at every step or many times a second (sent only:
#: :func:`unpack` leaves them to pymavlink, which turns their char arrays into str)
TELEMETRY: tuple[type[Frame], ...] = tuple(
    _layout(getattr(mavlink, f"MAVLink_{name}_message"))
    for name in ("named_value_float", "debug_vect", "attitude", "attitude_quaternion",
                 "local_position_ned", "position_target_local_ned", "global_position_int",
                 "vfr_hud")
)  # fmt: skip


class Encoder:
    """pymavlink's message builders (``mav.heartbeat_encode(...)`` of a ``MAVLink(None)``),
    except that those of the fast layouts and :data:`TELEMETRY` build a :class:`Frame`
    (same arguments, same bytes once packed; a signed link still packs with pymavlink)."""

    def __init__(self) -> None:
        self._mav = mavlink.MAVLink(None)
        for cls in (*_BY_ID.values(), *TELEMETRY):
            setattr(self, f"{cls.pymavlink.msgname.lower()}_encode", cls)

    def __getattr__(self, name: str) -> Any:  # every other builder: pymavlink's
        return getattr(self._mav, name)


def pack(msg: Frame, seq: int, system_id: int, component_id: int) -> bytes:
    """The unsigned MAVLink 2 frame of ``msg`` (bytes equal to pymavlink's)."""
    values = msg._to_wire(msg)
    if msg._from_wire is None:  # arrays: spread them out
        flat: list[Any] = []
        for value, (_, length) in zip(values, msg._wire, strict=True):
            if length:
                flat.extend(value)
            else:
                flat.append(value)
        values = flat
    payload = msg._struct.pack(*values).rstrip(b"\0") or b"\0"
    mid = msg._id
    body = _HEADER.pack(_MAGIC, len(payload), 0, 0, seq & 0xFF, system_id, component_id,
                        mid & 0xFFFF, mid >> 16) + payload  # fmt: skip
    crc = _mcrf4xx(msg._crc_extra, _mcrf4xx(memoryview(body)[1:], 0xFFFF))
    return body + _CRC.pack(crc)


def unpack(frame: bytes | memoryview) -> Frame | None:
    """The message of one whole unsigned MAVLink 2 frame of a fast layout; None if the
    frame is another message or signed (pymavlink's business) or its CRC is wrong."""
    if len(frame) < _HEADER_LEN + 2 or frame[0] != _MAGIC or frame[2] != 0:
        return None
    cls = _BY_ID.get(frame[7] | frame[8] << 8 | frame[9] << 16)
    size = frame[1]
    if cls is None or len(frame) != _HEADER_LEN + size + 2:
        return None
    end = _HEADER_LEN + size
    crc = _mcrf4xx(cls._crc_extra, _mcrf4xx(bytes(frame[1:end]), 0xFFFF))
    if crc != frame[end] | frame[end + 1] << 8:
        return None
    payload = bytes(frame[_HEADER_LEN:end])
    full = cls._struct.size
    if size > full:
        return None
    flat = cls._struct.unpack(payload + b"\0" * (full - size))
    if cls._from_wire is not None:
        return cls(*cls._from_wire(flat), frame[5], frame[6], frame[4])
    values: list[Any] = [None] * len(cls.fieldnames)
    i = 0
    for index, length in cls._wire:
        if length:
            values[index] = list(flat[i : i + length])
            i += length
        else:
            values[index] = flat[i]
            i += 1
    return cls(*values, frame[5], frame[6], frame[4])
