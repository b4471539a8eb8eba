"""The lockstep's fast frames (mavcontract.frames) against pymavlink itself.

For arbitrary field values of every fast message: the bytes we pack equal
pymavlink's (same sequence number and ids), we decode pymavlink's frames to
the fields pymavlink decodes, and no byte string makes the decoder raise.
The endpoint numbers its frames as a MAVLink link must (pymavlink's ``pack``
alone does not).
"""

from __future__ import annotations

import math
import re
import struct

from hypothesis import given, settings
from hypothesis import strategies as st

from mavcontract import frames
from mavcontract.udp import Endpoint, mavlink

FAST = [frames.HilSensor, frames.HilGps, frames.HilStateQuaternion,
        frames.HilActuatorControls, frames.BatteryStatus]  # fmt: skip

_INT = {"B": (0, 2**8 - 1), "b": (-(2**7), 2**7 - 1), "H": (0, 2**16 - 1),
        "h": (-(2**15), 2**15 - 1), "I": (0, 2**32 - 1), "i": (-(2**31), 2**31 - 1),
        "Q": (0, 2**64 - 1), "q": (-(2**63), 2**63 - 1)}  # fmt: skip


def _scalar(code: str) -> st.SearchStrategy:
    if code == "f":
        return st.floats(width=32)  # NaN and infinities included: they go on the wire too
    lo, hi = _INT[code]
    return st.integers(lo, hi)


def _values(cls: type[frames.Frame]) -> st.SearchStrategy:
    """Field values in declaration order, typed by pymavlink's struct format."""
    codes = [(int(n or 1), c) for n, c in re.findall(r"(\d*)([a-zA-Z])", cls._struct.format)]
    per_field: list[st.SearchStrategy | None] = [None] * len(cls.fieldnames)
    for (index, length), (count, code) in zip(cls._wire, codes, strict=True):
        if code == "s":  # char[count]: one bytes item
            per_field[index] = st.binary(max_size=count)
            continue
        assert count == (length or 1)
        item = _scalar(code)
        per_field[index] = st.lists(item, min_size=length, max_size=length) if length else item
    return st.tuples(*per_field)


def _same(a: object, b: object) -> bool:
    if isinstance(a, list) and isinstance(b, list):
        return len(a) == len(b) and all(_same(x, y) for x, y in zip(a, b, strict=True))
    if isinstance(a, float) and isinstance(b, float) and math.isnan(a):
        return math.isnan(b)
    return a == b


@settings(max_examples=60, deadline=None)
@given(data=st.data(), seq=st.integers(0, 255), sysid=st.integers(1, 255),
       compid=st.integers(0, 255))  # fmt: skip
def test_frames_are_pymavlinks_bytes_both_ways(
    data: st.DataObject, seq: int, sysid: int, compid: int
) -> None:
    cls = data.draw(st.sampled_from(FAST))
    values = data.draw(_values(cls))
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    theirs = bytes(cls.pymavlink(*values).pack(mav))
    ours = frames.pack(cls(*values), seq, sysid, compid)
    assert ours == theirs
    decoded = frames.unpack(theirs)
    reference = mavlink.MAVLink(None).decode(bytearray(theirs))
    assert decoded is not None and decoded.get_type() == reference.get_type()
    assert (decoded.get_srcSystem(), decoded.get_srcComponent(), decoded.get_seq()) == (
        sysid, compid, seq)  # fmt: skip
    for name in cls.fieldnames:
        assert _same(getattr(decoded, name), getattr(reference, name)), name


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=300))
def test_no_bytes_make_the_decoder_raise(blob: bytes) -> None:
    msg = frames.unpack(blob)
    assert msg is None or msg.get_type() in {c.pymavlink.msgname for c in FAST}


def test_a_corrupt_or_cut_frame_is_refused() -> None:
    good = frames.pack(frames.HilActuatorControls(7, [0.5] * 16, 129, 1), 3, 1, 1)
    assert frames.unpack(good) is not None
    flipped = bytearray(good)
    flipped[12] ^= 0x01
    assert frames.unpack(bytes(flipped)) is None  # the CRC catches it
    assert frames.unpack(good[:-1]) is None
    signed = bytearray(good)
    signed[2] = mavlink.MAVLINK_IFLAG_SIGNED
    assert frames.unpack(bytes(signed)) is None  # pymavlink's business


def test_endpoint_numbers_every_frame_it_sends() -> None:
    ep = Endpoint("udpout:127.0.0.1:9", 1, 51)
    try:
        msgs = [frames.HilSensor(*([0] * 16)),
                ep.mav.heartbeat_encode(2, 12, 0, 0, 0),
                frames.HilGps(*([0] * 15))]  # fmt: skip
        blob = b"".join(ep.pack(m) for m in msgs) + ep.pack(msgs[1])
        seqs = [m.get_seq() for m in mavlink.MAVLink(None).parse_buffer(blob) or []]
        assert seqs == [0, 1, 2, 3]
        assert [m.get_type() for m in ep.parse(blob)] == [
            "HIL_SENSOR", "HEARTBEAT", "HIL_GPS", "HEARTBEAT"]  # fmt: skip
    finally:
        ep.close()


def test_a_signed_link_signs_fast_messages_too() -> None:
    ep = Endpoint("udpout:127.0.0.1:9", 1, 1)
    try:
        ep.mav.signing.secret_key = bytes(32)
        ep.mav.signing.sign_outgoing = True
        buf = ep.pack(frames.HilActuatorControls(7, [0.25] * 16, 129, 1))
        assert buf[2] & mavlink.MAVLINK_IFLAG_SIGNED
        back = mavlink.MAVLink(None).decode(bytearray(buf))
        assert back.get_type() == "HIL_ACTUATOR_CONTROLS" and back.controls[0] == 0.25
    finally:
        ep.close()


def test_struct_layout_is_pymavlinks() -> None:
    for cls in FAST:
        assert cls._struct.size == struct.calcsize(cls.pymavlink.unpacker.format)
        assert sorted(i for i, _ in cls._wire) == list(range(len(cls.fieldnames)))


@settings(max_examples=80, deadline=None)
@given(data=st.data(), seq=st.integers(0, 255), sysid=st.integers(1, 255),
       compid=st.integers(0, 255))  # fmt: skip
def test_telemetry_frames_are_pymavlinks_bytes(
    data: st.DataObject, seq: int, sysid: int, compid: int
) -> None:
    # the streams a ground station gets many times a second: sent only, so the bytes
    # must be pymavlink's; pymavlink's own parser reads them back to the same fields
    cls = data.draw(st.sampled_from(frames.TELEMETRY))
    values = data.draw(_values(cls))
    mav = mavlink.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    ours = frames.pack(cls(*values), seq, sysid, compid)
    assert ours == bytes(cls.pymavlink(*values).pack(mav))
    assert frames.unpack(ours) is None  # decoding stays pymavlink's (char arrays as str)
    back = mavlink.MAVLink(None).decode(bytearray(ours))
    assert back.get_type() == cls.pymavlink.msgname


def test_the_encoder_builds_frames_for_fast_layouts_and_pymavlinks_for_the_rest() -> None:
    enc = frames.Encoder()
    mav = mavlink.MAVLink(None, srcSystem=1, srcComponent=1)
    quat = enc.attitude_quaternion_encode(7, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)  # extension
    assert isinstance(quat, frames.Frame) and list(quat.repr_offset_q) == [0, 0, 0, 0]
    ref = mav.attitude_quaternion_encode(7, 1.0, 0.0, 0.0, 0.0, 0.1, 0.2, 0.3)
    assert bytes(quat.pack(mav)) == bytes(ref.pack(mav))
    assert isinstance(enc.hil_sensor_encode(*([0] * 16)), frames.Frame)
    beat = enc.heartbeat_encode(2, 12, 0, 0, 3)
    assert not isinstance(beat, frames.Frame) and beat.get_type() == "HEARTBEAT"
