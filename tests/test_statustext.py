"""The ground tools put long STATUSTEXTs back together (gcs.statustext), as the
autopilot splits them (MAVLink 2 chunks), whatever the text and interleaving."""

from __future__ import annotations

from typing import Any

from hypothesis import given
from hypothesis import strategies as st
from pymavlink.dialects.v20 import common as mavlink

from autopilot.node import AutopilotNode, AutopilotOptions
from autopilot.supervisor import Variant
from gcs.statustext import PENDING_MAX, StatusTexts
from mavcontract.presets import get_preset

_NODE = AutopilotNode(AutopilotOptions(get_preset("paper"), Variant.DUAL, None, gcs=[]),
                      echo=lambda _text: None)  # fmt: skip
_TEXT = st.text(st.characters(min_codepoint=32, max_codepoint=126), max_size=260)


def _wire(text: str, system: int = 1) -> list[Any]:
    """The autopilot's STATUSTEXT chunks of ``text`` as a ground station decodes them."""
    tx = mavlink.MAVLink(None, srcSystem=system, srcComponent=1)
    rx = mavlink.MAVLink(None)
    return [rx.decode(bytearray(msg.pack(tx))) for _dest, msg in _NODE.gcs.say(text)]


@given(_TEXT)
def test_a_text_comes_back_whole_once_at_its_last_chunk(text: str) -> None:
    chunks, texts = _wire(text), StatusTexts()
    got = [texts.add(m) for m in chunks]
    assert got[-1] == text and all(g is None for g in got[:-1])


@given(_TEXT, _TEXT, st.randoms())
def test_two_senders_interleaved_each_come_back_whole(a: str, b: str, rnd: Any) -> None:
    queues = [_wire(a, system=1), _wire(b, system=2)]
    texts, whole = StatusTexts(), []
    while any(queues):
        q = rnd.choice([q for q in queues if q])  # each sender's chunks stay in order
        if (text := texts.add(q.pop(0))) is not None:
            whole.append(text)
    assert sorted(whole) == sorted([a, b])


def test_a_text_whose_end_never_comes_is_dropped_not_kept() -> None:
    texts = StatusTexts()
    for i in range(PENDING_MAX + 5):
        first = _wire("x" * 120 + str(i))[0]  # only the first chunk of each arrives
        assert texts.add(first) is None
    assert len(texts._pending) == PENDING_MAX
