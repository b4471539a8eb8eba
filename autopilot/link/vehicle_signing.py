"""The vehicle's signing: where its key comes from, SETUP_SIGNING, and what is kept on disk.

Signing is off unless a key is given (``autopilot serve --signing-key FILE``)
or installed by a ground station (SETUP_SIGNING, as ``gcs signing setup``
sends it), or one was installed before and kept in the state directory
(``STATE/signing_key``, owner-only). When on, it applies to every
ground-station link, each with its own link id, streams and counts
(:class:`mavcontract.signing.LinkSigning`); the sim link is never signed.

While signing is off, anyone on a ground-station link can install a key
(trust on first use, as over a cable); once it is on, only a SETUP_SIGNING
signed with the current key reaches us, so only a key holder can change the
key, or turn signing off (all-zero key and time stamp).

Our time stamp is saved, write-then-rename, in ``STATE/signing_timestamp``
(or ``FILE.timestamp`` beside a ``--signing-key`` file when there is no state
directory) every ``SAVE_S`` and at exit; at start the later of it and the
clock is used. The key itself is never printed: only its fingerprint.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from mavcontract.signing import LinkSigning, SigningError, fingerprint, read_key, write_key
from mavcontract.udp import Endpoint

__all__ = ["SAVE_S", "SigningError", "VehicleSigning"]

SAVE_S = 10.0
KEY_NAME = "signing_key"
TIMESTAMP_NAME = "signing_timestamp"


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
    """

    def __init__(
        self, key_file: Path | None, state_dir: Path | None,
        say: Callable[[str], None] = lambda _text: None,
    ) -> None:  # fmt: skip
        self.state_dir = state_dir
        self.say = say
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
        self.links: list[LinkSigning] = []
        self._saved_at = time.monotonic()

    def describe(self) -> str:
        if self.key is None:
            return "signing off"
        return f"signing on (key {fingerprint(self.key)} from {self.source})"

    def apply(self, endpoints: list[Endpoint], timestamp: int = 0) -> None:
        """Sign every endpoint with the current key (or stop signing with none)."""
        start = max([timestamp, self._stored_timestamp()] + [s.sync() for s in self.links])
        self.links = []
        for i, ep in enumerate(endpoints):
            if self.key is None:
                ep.signing = None
                ep.mav.signing.sign_outgoing = False
                ep.mav.signing.secret_key = None
                continue
            link = LinkSigning(self.key, start, link_id=i, say=self.say)
            link.attach(ep.mav)
            ep.signing = link
            self.links.append(link)

    def on_setup_signing(self, m: Any, endpoints: list[Endpoint]) -> str:
        """Install (or, all zero, remove) the key of a SETUP_SIGNING; what was done."""
        self.save(force=True)  # the time stamp so far: it must not go back if signing returns
        key = bytes(m.secret_key)
        sender = f"{m.get_srcSystem()}/{m.get_srcComponent()}"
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
            self.apply(endpoints, int(m.initial_timestamp))
            text = f"signing on: key {fingerprint(key)} from {sender}, {kept}"
        self.say(text)
        self.save(force=True)
        return text

    def refused(self) -> dict[str, int]:
        """Frames refused so far, by reason, over all links."""
        out: dict[str, int] = {}
        for link in self.links:
            for reason, n in link.refused.items():
                out[reason] = out.get(reason, 0) + n
        return out

    def _stored_timestamp(self) -> int:
        path = self.timestamp_path
        if path is None or not path.exists():
            return 0
        try:
            return int(path.read_text(encoding="ascii").strip())
        except (OSError, ValueError):
            self.say(f"signing: {path} holds no time stamp: ignored")
            return 0

    def save(self, force: bool = False) -> None:
        """Write our latest time stamp (write, then rename) if ``SAVE_S`` passed, or ``force``."""
        now = time.monotonic()
        path = self.timestamp_path
        if path is None or not self.links or (not force and now - self._saved_at < SAVE_S):
            return
        self._saved_at = now
        stamp = max(link.sync() for link in self.links)
        tmp = path.with_name(path.name + ".tmp")
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            tmp.write_text(f"{stamp}\n", encoding="ascii")
            tmp.replace(path)
        except OSError as exc:
            self.say(f"signing: cannot save the time stamp to {path}: {exc}")
