"""Long STATUSTEXTs put back together, as QGroundControl and MAVProxy do.

A text over 50 bytes comes as MAVLink 2 chunks: the same non-zero ``id``, ``chunk_seq``
0, 1, ..., the last chunk shorter than 50 bytes (empty if the text fills the one
before). A text with ``id`` 0 is whole. Chunks are kept per sender and id; a text
whose end never comes is dropped once :data:`PENDING_MAX` newer ones wait.
"""

from __future__ import annotations

from typing import Any

__all__ = ["PENDING_MAX", "StatusTexts"]

CHUNK_BYTES = 50  # STATUSTEXT.text is char[50]
PENDING_MAX = 8  # unfinished texts kept at once (per StatusTexts)


class StatusTexts:
    """Feed every STATUSTEXT to :meth:`add`; it returns each whole text once."""

    def __init__(self) -> None:
        self._pending: dict[tuple[int, int, int], dict[int, str]] = {}

    def add(self, m: Any) -> str | None:
        """The whole text ``m`` ends (or is), else None while chunks are missing."""
        text = str(m.text)
        chunk_id = int(getattr(m, "id", 0) or 0)
        if chunk_id == 0:
            return text
        key = (m.get_srcSystem(), m.get_srcComponent(), chunk_id)
        seq = int(getattr(m, "chunk_seq", 0) or 0)
        if seq == 0:
            self._pending.pop(key, None)  # a new text under a reused id
        parts = self._pending.setdefault(key, {})
        parts[seq] = text
        if len(text.encode("utf-8", "replace")) >= CHUNK_BYTES:
            while len(self._pending) > PENDING_MAX:
                del self._pending[next(iter(self._pending))]
            return None
        del self._pending[key]
        return "".join(parts[k] for k in sorted(parts))
