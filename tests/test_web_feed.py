"""The web view's buffers and feed: bounded, in time order, and what a page streams is
what the buffer holds (Hypothesis over samples and over MAVLink messages)."""

from __future__ import annotations

import math
from typing import Any

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from pymavlink import mavutil

from gcs.web.buffers import START, Cursor, Envelope, Rows, Runs, Sampled
from gcs.web.feed import CAPACITY, Feed, law_runs_of_events
from mavcontract.streams import Law, event_text

M = mavutil.mavlink
times = st.floats(0.0, 1000.0, allow_nan=False)
values = st.floats(allow_nan=True, allow_infinity=True, width=32)
samples = st.lists(st.tuples(times, values), max_size=400).map(sorted)


class Reader:
    """A page's copy of one buffer, kept as ``Feed.delta`` tells (stream or replace)."""

    def __init__(self) -> None:
        self.cursor: Cursor = START
        self.rows: list[tuple[Any, ...]] = []

    def sync(self, buf: Rows) -> None:
        self.cursor, replace, rows = buf.delta(self.cursor)
        self.rows = list(rows) if replace else self.rows + rows


@settings(max_examples=150, deadline=None)
@given(samples, st.integers(4, 40), st.floats(0.01, 5.0), st.integers(1, 9))
def test_envelope_is_bounded_ordered_keeps_the_extremes_and_streams_whole(
    data: list[tuple[float, float]], capacity: int, width: float, every: int
) -> None:
    env, reader = Envelope("P", capacity, width), Reader()
    for i, (t, v) in enumerate(data):
        env.add(t, v)
        if i % every == 0:
            reader.sync(env)
    env.flush()
    reader.sync(env)
    assert len(env.rows) < capacity
    assert reader.rows == env.rows
    ts = [r[0] for r in env.rows]
    assert ts == sorted(ts)
    finite = [v for _, v in data if math.isfinite(v)]
    if finite:  # the first bucket's sample is always kept, so its extremes are
        assert env.rows
        assert max(r[1] for r in env.rows) <= max(finite)
        assert min(r[1] for r in env.rows) >= min(finite)
    if finite and len(env.rows) >= 2:  # nothing above the envelope's max, whatever decimation
        assert max(finite) == max(r[1] for r in env.rows)
        assert min(finite) == min(r[1] for r in env.rows)


@settings(max_examples=150, deadline=None)
@given(samples, st.integers(4, 40), st.floats(0.01, 5.0))
def test_sampled_is_bounded_one_row_per_bucket_and_streams_whole(
    data: list[tuple[float, float]], capacity: int, width: float
) -> None:
    buf, reader = Sampled(("t", "x"), capacity, width), Reader()
    for t, v in data:
        buf.add((t, v))
        reader.sync(buf)
    assert len(buf.rows) < capacity and reader.rows == buf.rows
    buckets = [math.floor(r[0] / buf.width_s) for r in buf.rows]
    assert buckets == sorted(set(buckets))  # one row per bucket, in order
    assert all(math.isfinite(r[1]) for r in buf.rows)


@settings(max_examples=150, deadline=None)
@given(st.lists(st.tuples(times, st.sampled_from([0.0, 1.0, math.nan])), max_size=300).map(sorted))
def test_runs_tile_time_and_change_value_at_each_boundary(data: list[tuple[float, float]]) -> None:
    runs, reader = Runs(CAPACITY), Reader()
    for t, v in data:
        runs.add(t, v)
        reader.sync(runs)
    assert reader.rows == runs.rows
    for (_s0, e0, v0), (s1, _e1, v1) in zip(runs.rows, runs.rows[1:], strict=False):
        assert e0 == s1 and v0 != v1
    assert all(s <= e for s, e, _ in runs.rows)
    kept = [(t, v) for t, v in data if not math.isnan(v)]
    if kept:
        assert runs.rows[-1][2] == kept[-1][1] and runs.rows[-1][1] == kept[-1][0]


def test_runs_of_events_follow_the_switches() -> None:
    texts = [event_text("warning", 1.0, 0.7, 0.3, Law.EULER),
             event_text("switch", 2.0, 0.7, 0.3, Law.GEOMETRIC),
             event_text("switch_back", 7.0, 0.4, 0.1, Law.EULER)]  # fmt: skip
    events = [(t, text.split(" ")[0], text) for t, text in zip((3.0, 4.0, 9.0), texts, strict=True)]
    assert law_runs_of_events(events, 0.0, 12.0) == [(0.0, 4.0, 0.0), (4.0, 9.0, 1.0),
                                                     (9.0, 12.0, 0.0)]  # fmt: skip


# -- the feed, from MAVLink messages -------------------------------------------------
def _msg(kind: str, t: float, a: float, b: float, c: float, text: str) -> Any:
    """One message of ``kind`` at vehicle time ``t`` [s] (fields from a, b, c), as the
    link would deliver it: encoded and parsed by pymavlink."""
    ms = int(t * 1e3)
    if kind == "nvf":
        name = text[:1] if text[:1] in "Pl" else "Psi"
        msg = M.MAVLink_named_value_float_message(ms, {"P": b"P", "l": b"law"}.get(name, b"Psi"), a)
    elif kind == "sup":
        msg = M.MAVLink_debug_vect_message(b"SUP", int(t * 1e6), a, b, c)
    elif kind == "local":
        msg = M.MAVLink_local_position_ned_message(ms, a, b, c, 0, 0, 0)
    elif kind == "target":
        msg = M.MAVLink_position_target_local_ned_message(ms, 1, 0, a, b, c, *[0.0] * 8)
    elif kind == "global":
        msg = M.MAVLink_global_position_int_message(
            ms, int(a * 1e5), int(b * 1e5), 500, int(c * 1e3), 0, 0, 0, 0
        )
    elif kind == "text":
        msg = M.MAVLink_statustext_message(int(abs(a)) % 8, text.encode()[:50])
    elif kind == "battery":
        msg = M.MAVLink_battery_status_message(
            0,
            0,
            0,
            0,
            [int(abs(a)) % 65536] * 10,
            -1,
            -1,
            -1,
            int(b) % 101 if math.isfinite(b) else -1,
        )
    else:
        msg = M.MAVLink_heartbeat_message(2, 12, 1, int(abs(a)) % 2**32, 3, 3)
    mav = M.MAVLink(None, srcSystem=1, srcComponent=1)
    buf = msg.pack(mav)
    parsed = M.MAVLink(None).parse_buffer(buf)
    assert parsed
    return parsed[0]


numbers = st.floats(-1e3, 1e3, allow_nan=False)
messages = st.lists(
    st.tuples(
        st.sampled_from(
            ["nvf", "sup", "local", "target", "global", "text", "battery", "heartbeat"]
        ),
        st.floats(0.0, 3600.0),
        numbers,
        numbers,
        numbers,
        st.sampled_from(
            [
                "P",
                "law",
                "Psi",
                "switch t=3.00s P=0.7 Psi=0.2 geometric",
                "warning t=1.5s",
                "Failsafe: link lost",
                "switch_back t=x",
            ]
        ),
    ),
    max_size=120,
)


@settings(max_examples=100, deadline=None)
@given(messages)
def test_feed_takes_any_message_sequence_and_a_page_sees_what_it_holds(
    msgs: list[tuple[str, float, float, float, float, str]],
) -> None:
    feed = Feed(capacity=16)
    cursors: dict[str, Cursor] = {}
    pages: dict[str, list[dict[str, list[Any]]]] = {}
    for kind, t, a, b, c, text in msgs:
        feed.add(_msg(kind, t, a, b, c, text))
        out, _info = feed.delta(cursors, -1)
        for name, (replace, cols) in out.items():
            pages[name] = [cols] if replace else [*pages.get(name, []), cols]
    for name, buf in feed.series().items():
        assert len(buf.rows) <= 16 + 1
        seen = [c for part in pages.get(name, []) for c in zip(*part.values(), strict=True)]
        assert seen == [tuple(r) for r in buf.rows], name
        if name not in ("events", "what_if", "law", "what_if_law"):
            ts = [r[0] for r in buf.rows]
            assert ts == sorted(ts), name


def test_ten_minute_flight_stays_within_the_buffers() -> None:
    """A 10-minute flight at our rates (SUP every 10 ms step, P/Psi/law, position and
    reference at 10 Hz): every series within CAPACITY rows, the whole flight still in view,
    and the first page load bounded by that."""
    from bokeh.document import Document
    from bokeh.embed.util import standalone_docs_json

    from gcs.web.page import build_page

    feed = Feed()
    for step in range(60_000):
        t = 2.0 + step * 0.01
        p, psi = 0.5 + 0.4 * math.sin(t / 7.0), 0.5 + 0.5 * math.cos(t / 3.0)
        feed.add(_msg("sup", t, p, psi, t - 2.0, ""))
        if step % 10 == 0:
            feed.add(_msg("local", t, math.cos(t), math.sin(t), -5.0, ""))
            feed.add(_msg("target", t, math.cos(t), math.sin(t), -5.0, ""))
            feed.add(_msg("nvf", t, float(p > 0.65), 0, 0, "law"))
    feed.finish()
    for name, buf in feed.series().items():
        assert len(buf.rows) <= CAPACITY, name
    assert feed.p.rows[0][0] == pytest.approx(2.0) and feed.p.rows[-1][0] > 600.0
    assert feed.track.rows[0][0] == pytest.approx(2.0, abs=0.2)
    assert max(r[1] for r in feed.p.rows) == pytest.approx(0.9, abs=1e-3)  # the peaks kept
    doc = Document()
    build_page(feed, "ten minutes", replay=True)(doc)
    size = len(str(standalone_docs_json([doc])))
    rows = sum(len(b.rows) * len(b.names) for b in feed.series().values())
    assert size < 40 * rows + 500_000  # the document is the buffers, not the 60 000 steps


def test_another_vehicles_log_shows_its_track_and_not_in_log_for_the_rest() -> None:
    """An ArduPilot-like log: heartbeats and GLOBAL_POSITION_INT only. The track comes
    from the fixes (NED about the first one); our switch values read "not in log"."""
    from bokeh.document import Document

    from gcs.flightlog import NOT_IN_LOG
    from gcs.web.page import build_page

    feed = Feed(NOT_IN_LOG)
    heartbeat = M.MAVLink_heartbeat_message(M.MAV_TYPE_QUADROTOR, M.MAV_AUTOPILOT_ARDUPILOTMEGA,
                                            M.MAV_MODE_FLAG_SAFETY_ARMED, 5, 4, 3)  # fmt: skip
    feed.add(M.MAVLink(None).parse_buffer(heartbeat.pack(M.MAVLink(None)))[0])
    for k in range(50):  # 1 m north per second at 5 Hz, 3 m up
        t = k * 0.2
        fix = M.MAVLink_global_position_int_message(
            int(t * 1e3), int((47.0 + t / 111_195.0) * 1e7), int(8.0 * 1e7), 503_000, 3000,
            0, 0, 0, 0)  # fmt: skip
        feed.add(M.MAVLink(None).parse_buffer(fix.pack(M.MAVLink(None)))[0])
    north = [r[1] for r in feed.track.rows]
    assert len(north) >= 45 and north[0] == pytest.approx(0.0, abs=1e-6)
    assert north[-1] == pytest.approx(9.8, abs=0.1)
    assert all(r[3] == pytest.approx(3.0) for r in feed.track.rows)
    doc = Document()
    build_page(feed, "someone else's log", replay=True)(doc)
    status = doc.get_model_by_name("status").text
    assert "<td>yes</td>" in status  # armed, from the heartbeat
    for key in ("law", "tier", "energy", "battery"):
        assert f"<b>{key}</b></td><td>{NOT_IN_LOG}</td>" in status, key
    assert not feed.p.rows and not feed.law.rows and not feed.events.rows
    titles = [m.text for m in doc.models if type(m).__name__ == "Title" and m.text]
    assert sum(t.endswith(f": {NOT_IN_LOG}") for t in titles) == 3  # P, Psi, the law band


def test_the_feed_follows_the_first_vehicle_it_hears() -> None:
    feed = Feed()
    for i, (system, p) in enumerate(((1, 0.3), (2, 0.9), (1, 0.4)), start=1):
        mav = M.MAVLink(None, srcSystem=system, srcComponent=1)
        for msg in (M.MAVLink_heartbeat_message(2, 12, 0, 0, 3, 3),
                    M.MAVLink_named_value_float_message(1000 * i, b"P", p),
                    M.MAVLink_named_value_float_message(1000 * i + 500, b"P", p)):  # fmt: skip
            feed.add(M.MAVLink(None).parse_buffer(msg.pack(mav))[0])
    feed.finish()
    assert [round(r[1], 3) for r in feed.p.rows] == [0.3, 0.3, 0.4, 0.4]  # not system 2's
