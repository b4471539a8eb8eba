"""The vehicle's signing: where its key comes from, SETUP_SIGNING, and what is kept on disk.

Signing is off unless a key is given (``autopilot serve --signing-key FILE``)
or installed by a ground station (SETUP_SIGNING, as ``gcs signing setup``
sends it), or one was installed before and kept in the state directory
(``STATE/signing_key``, owner-only). When on, it applies to every
ground-station link, each signing with its own link id, all checked against
one :class:`mavcontract.signing.SigningState` (the last time stamp of every
sender's stream, whichever link it came in on); the sim link is never signed.

SETUP_SIGNING is taken only from the link the operator named
(``--signing-setup-link URL``, one of the ``--gcs`` links), as ArduPilot
takes it only on its USB link; from any other link it is refused and said,
signed or not, so nobody on a ground-station port can install a key (and
lock the real ground station out) while signing is off. On the setup link,
while signing is off anyone may install a key (trust on first use, as over a
cable); once it is on, only a SETUP_SIGNING signed with the current key
reaches us, so only a key holder can change the key, or turn signing off
(all-zero key and time stamp).

Our time stamp is saved (``autopilot.statefile``: write, then rename) in
``STATE/signing_timestamp`` (or ``FILE.timestamp`` beside a ``--signing-key``
file when there is no state directory) every ``SAVE_S`` and at exit; at start
the later of it and the clock is used. A time stamp file that is not one is
set aside as ``.corrupt`` and said in one line. The key itself is never
printed: only its fingerprint.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from autopilot.statefile import read_json, reject, write_json
from mavcontract.signing import SigningError, SigningState, fingerprint, read_key, write_key
from mavcontract.udp import Endpoint

__all__ = ["SAVE_S", "SigningError", "VehicleSigning", "read_timestamp"]

SAVE_S = 10.0
KEY_NAME = "signing_key"
TIMESTAMP_NAME = "signing_timestamp"
MAX_TIMESTAMP = (1 << 48) - 1  # the frame carries 6 bytes


def read_timestamp(path: Path) -> tuple[int, str | None]:
    """The time stamp kept in ``path`` (0 if none) and what to say: a file that is not
    a time stamp (a JSON integer 0..2^48-1) is set aside as ``.corrupt``."""
    value, note = read_json(path)
    if value is None:
        return 0, note
    if type(value) is not int or not 0 <= value <= MAX_TIMESTAMP:
        return 0, reject(path, f"not a time stamp 0..{MAX_TIMESTAMP}")
    return value, None


class VehicleSigning:
    """Signing for the ground-station links of one vehicle.

    Parameters
    ----------
    key_file : Path or None
        ``--signing-key``: the key to use (read now; SigningError if it is not one).
    state_dir : Path or None
        Where an installed key and the time stamp are kept.
    say : callable
        Log lines (never the key).
    setup_link : str or None
        ``--signing-setup-link``: the connection string of the only link SETUP_SIGNING
        is taken from (None: from none).
    """

    def __init__(
        self, key_file: Path | None, state_dir: Path | None,
        say: Callable[[str], None] = lambda _text: None, setup_link: str | None = None,
    ) -> None:  # fmt: skip
        self.state_dir = state_dir
        self.say = say
        self.setup_link = setup_link
        self.key: bytes | None = None
        self.source = "off"
        if key_file is not None:
            self.key, self.source = read_key(key_file), str(key_file)
        elif state_dir is not None and (state_dir / KEY_NAME).exists():
            self.key, self.source = read_key(state_dir / KEY_NAME), str(state_dir / KEY_NAME)
        if state_dir is not None:
            self.timestamp_path: Path | None = state_dir / TIMESTAMP_NAME
        elif key_file is not None:
            self.timestamp_path = key_file.with_name(key_file.name + ".timestamp")
        else:
            self.timestamp_path = None
        self.state: SigningState | None = None  # shared by every link while signing is on
        self._saved_at = time.monotonic()

    def describe(self) -> str:
        if self.key is None:
            return "signing off"
        return f"signing on (key {fingerprint(self.key)} from {self.source})"

    def apply(self, endpoints: list[Endpoint], timestamp: int = 0) -> None:
        """Sign every endpoint with the current key, all checked against one shared
        state (or stop signing with none)."""
        old = self.state.sync() if self.state is not None else 0
        start = max(timestamp, self._stored_timestamp(), old)
        self.state = None if self.key is None else SigningState(self.key, start, self.say)
        for i, ep in enumerate(endpoints):
            if self.state is None:
                ep.signing = None
                ep.mav.signing.sign_outgoing = False
                ep.mav.signing.secret_key = None
            else:
                ep.signing = self.state.link(ep.mav, i)

    def on_setup_signing(self, m: Any, endpoints: list[Endpoint], via: Endpoint) -> str:
        """Install (or, all zero, remove) the key of a SETUP_SIGNING that came in on
        ``via``, if that is the setup link; what was done."""
        sender = f"{m.get_srcSystem()}/{m.get_srcComponent()}"
        if via.url != self.setup_link:
            named = f"only {self.setup_link}" if self.setup_link else "no link named"
            text = (f"SETUP_SIGNING refused: {via.url} is not the setup link ({named}; "
                    f"autopilot serve --signing-setup-link); from {sender}")  # fmt: skip
            self.say(text)
            return text
        self.save(force=True)  # the time stamp so far: it must not go back if signing returns
        key = bytes(m.secret_key)
        if not any(key) and m.initial_timestamp == 0:
            self.key, self.source = None, "off"
            if self.state_dir is not None:
                (self.state_dir / KEY_NAME).unlink(missing_ok=True)
            self.apply(endpoints)
            text = f"signing off (by {sender})"
        else:
            self.key, self.source = key, f"SETUP_SIGNING from {sender}"
            kept = "not kept (no state directory)"
            if self.state_dir is not None:
                self.state_dir.mkdir(parents=True, exist_ok=True)
                write_key(self.state_dir / KEY_NAME, key)
                kept = "kept in the state directory"
            self.apply(endpoints, min(int(m.initial_timestamp), MAX_TIMESTAMP))
            text = f"signing on: key {fingerprint(key)} from {sender}, {kept}"
        self.say(text)
        self.save(force=True)
        return text

    def refused(self) -> dict[str, int]:
        """Frames refused so far (since the key was set), by reason, over all links."""
        return dict(self.state.refused) if self.state is not None else {}

    def _stored_timestamp(self) -> int:
        if self.timestamp_path is None:
            return 0
        stamp, note = read_timestamp(self.timestamp_path)
        if note is not None:
            self.say(f"signing: {note}")
        return stamp

    def save(self, force: bool = False) -> None:
        """Write our latest time stamp (write, then rename) if ``SAVE_S`` passed, or ``force``."""
        now = time.monotonic()
        if self.state is None or (not force and now - self._saved_at < SAVE_S):
            return
        self._saved_at = now
        stamp = self.state.sync()  # also when not kept: what we send follows the clock
        path = self.timestamp_path
        if path is None:
            return
        try:
            write_json(path, stamp)
        except OSError as exc:
            self.say(f"signing: cannot save the time stamp to {path}: {exc}")
