"""MAVLink 2 message signing for a link: keys, our time stamp, and the checks on what comes in.

The frame (common.xml, "message signing"): incompat flag 0x01, then after the
CRC a 13-byte block: link id (1 byte), time stamp (6 bytes little-endian, in
10 us since 2015-01-01 00:00 UTC) and signature, the first 6 bytes of
SHA-256(key + frame up to and including the time stamp).

Outgoing frames are signed by pymavlink (``mav.signing``: key, link id, our
time stamp, +1 per frame). Incoming frames are checked here rather than by
pymavlink's parser, so every refusal is counted by its reason, and so a frame
is verified *before* its time stamp is believed (pymavlink records a stream's
time stamp before checking the signature, so one forged frame with a time
stamp far ahead would lock that stream out). When signing is on a frame is
refused, and counted, if it is:

- ``mavlink1``: MAVLink 1 (it cannot be signed);
- ``unsigned``: MAVLink 2 without a signature;
- ``bad_signature``: signed with another key (or altered);
- ``replayed``: time stamp not after the last one of its stream
  (link id, system, component);
- ``stale``: a new stream whose time stamp is more than a minute behind ours.

A stream is the sender's (link id, system, component), whichever of our
links it arrives on: one :class:`SigningState` holds the last time stamp of
every stream, our time stamp and the counts for all the links of a vehicle,
so a frame taken on one link and replayed onto another is refused as well.
Each link signs what it sends with its own link id (:class:`LinkSigning`).

Our time stamp is the wall clock or the last one seen, whichever is later
(``autopilot.link.vehicle_signing`` keeps it across restarts). The key is
never printed, logged or exposed as a parameter: only its fingerprint.
"""

from __future__ import annotations

import hashlib
import os
import secrets
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

__all__ = [
    "KEY_BYTES",
    "LinkSigning",
    "SigningError",
    "SigningState",
    "fingerprint",
    "now_timestamp",
    "read_key",
    "signature_ok",
    "write_key",
]

KEY_BYTES = 32
EPOCH_2015 = 1420070400  # Unix time of 2015-01-01 00:00 UTC
TICKS_PER_S = 100_000  # time stamp unit: 10 us
STALE_TICKS = 60 * TICKS_PER_S  # a new stream may be at most one minute behind us
SIGNED_FLAG = 0x01
SIGNATURE_BLOCK = 13
REASONS = ("mavlink1", "unsigned", "bad_signature", "replayed", "stale")


class SigningError(ValueError):
    """A key file that cannot be read or written as a key."""


def now_timestamp() -> int:
    """The signing time stamp of the wall clock now (10 us since 2015-01-01 UTC)."""
    return int((time.time() - EPOCH_2015) * TICKS_PER_S)


def fingerprint(key: bytes) -> str:
    """Something to show for a key without showing it: 8 hex digits of its SHA-256."""
    return hashlib.sha256(key).hexdigest()[:8]


def read_key(path: Path) -> bytes:
    """The 32-byte key of a key file (64 hex digits, as ``gcs signing keygen`` writes)."""
    try:
        text = path.read_text(encoding="ascii").strip()
        key = bytes.fromhex(text)
    except (OSError, UnicodeDecodeError) as exc:
        raise SigningError(f"cannot read the signing key {path}: {exc}") from None
    except ValueError:
        raise SigningError(f"{path} is not a signing key (64 hex digits)") from None
    if len(key) != KEY_BYTES:
        raise SigningError(f"{path} is not a signing key (64 hex digits, got {len(text)})")
    return key


def write_key(path: Path, key: bytes | None = None) -> bytes:
    """Write ``key`` (default: a new random one) to ``path``, readable by its owner only,
    atomically (a new file, then rename); returns the key."""
    key = key if key is not None else secrets.token_bytes(KEY_BYTES)
    tmp = path.with_name(path.name + ".tmp")
    fd = os.open(tmp, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    with os.fdopen(fd, "w", encoding="ascii") as f:
        f.write(key.hex() + "\n")
    tmp.replace(path)
    return key


class SigningState:
    """The signing memory of one vehicle, shared by all its links.

    Parameters
    ----------
    key : bytes
        The 32-byte secret key.
    timestamp : int
        Our time stamp to start from (10 us since 2015); the wall clock if later.
    say : callable
        Gets a line for the log at the 1st, 2nd, 4th, 8th... refusal of each reason.

    Attributes
    ----------
    streams : dict
        Last accepted time stamp of each (link id, system, component) stream.
    refused : dict
        Frames refused so far, by reason (``REASONS``), over all links.
    accepted : int
        Frames accepted so far, over all links.
    """

    def __init__(
        self, key: bytes, timestamp: int = 0, say: Callable[[str], None] = lambda _text: None,
    ) -> None:  # fmt: skip
        if len(key) != KEY_BYTES:
            raise SigningError(f"a signing key has {KEY_BYTES} bytes, not {len(key)}")
        self.key = key
        self.say = say
        self.streams: dict[tuple[int, int, int], int] = {}
        self.refused = dict.fromkeys(REASONS, 0)
        self.accepted = 0
        self.timestamp = max(now_timestamp(), timestamp)
        self._mavs: list[Any] = []

    def link(self, mav: Any, link_id: int) -> LinkSigning:
        """Have pymavlink sign everything ``mav`` sends (link id ``link_id``, from our time
        stamp on); the link's check of what comes in, against this shared state."""
        mav.signing.secret_key = self.key
        mav.signing.link_id = link_id & 0xFF
        mav.signing.timestamp = self.timestamp
        mav.signing.sign_outgoing = True
        self._mavs.append(mav)
        return LinkSigning(self, link_id & 0xFF)

    def sync(self) -> int:
        """Our time stamp now: the latest of the wall clock, ours, any link's (pymavlink
        advances each by one per frame it signs) and the last seen; every link goes on
        from there. (With the clock in it, a new stream is judged stale against the time
        of day, not against when we started.)"""
        self.timestamp = max(self.timestamp, now_timestamp())
        for mav in self._mavs:
            self.timestamp = max(self.timestamp, int(mav.signing.timestamp))
        for mav in self._mavs:
            mav.signing.timestamp = self.timestamp
        return self.timestamp

    def accept(self, msg: Any) -> bool:
        """True if ``msg`` (a parsed message, its raw frame in ``get_msgbuf()``) may be
        handled; else counted by its reason and False."""
        frame = bytes(msg.get_msgbuf())
        reason = self.check(frame, msg.get_srcSystem(), msg.get_srcComponent())
        if reason is None:
            self.accepted += 1
            return True
        n = self.refused[reason] = self.refused[reason] + 1
        if n & (n - 1) == 0:  # 1, 2, 4, 8...: the log shows it without a flood
            src = f"{msg.get_srcSystem()}/{msg.get_srcComponent()}"
            self.say(f"signing: refused {n} {reason} frame(s), last from {src} ({msg.get_type()})")
        return False

    def check(self, frame: bytes, system: int, component: int) -> str | None:
        """Why the raw ``frame`` from ``system``/``component`` is refused (a ``REASONS``
        entry), or None: accepted, and its stream's time stamp recorded."""
        if not frame or frame[0] != 0xFD:
            return "mavlink1"
        if not frame[2] & SIGNED_FLAG or len(frame) < 12 + SIGNATURE_BLOCK:
            return "unsigned"
        link_id = frame[-SIGNATURE_BLOCK]
        stamp = int.from_bytes(frame[-12:-6], "little")
        if not signature_ok(frame, self.key):
            return "bad_signature"
        self.sync()
        stream = (link_id, system, component)
        last = self.streams.get(stream)
        if last is not None and stamp <= last:
            return "replayed"
        if last is None and stamp + STALE_TICKS < self.timestamp:
            return "stale"
        self.streams[stream] = stamp
        if stamp > self.timestamp:
            self.timestamp = stamp
            self.sync()
        return None


def signature_ok(frame: bytes, key: bytes) -> bool:
    """True if ``frame`` (a whole signed MAVLink 2 frame) carries the signature of ``key``."""
    if len(frame) < 12 + SIGNATURE_BLOCK or frame[0] != 0xFD or not frame[2] & SIGNED_FLAG:
        return False
    digest = hashlib.sha256(key + frame[:-6]).digest()[:6]
    return secrets.compare_digest(digest, frame[-6:])


class LinkSigning:
    """The signing of one link: its link id, and the check of what it receives
    against the vehicle's shared :class:`SigningState` (made by ``SigningState.link``)."""

    def __init__(self, state: SigningState, link_id: int) -> None:
        self.state = state
        self.link_id = link_id

    def accept(self, msg: Any) -> bool:
        """``SigningState.accept``: may ``msg``, which came in on this link, be handled?"""
        return self.state.accept(msg)
