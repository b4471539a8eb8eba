"""The outbox coalesces frames into datagrams: nothing lost, order kept per address,
no datagram past its size (unless one frame alone is larger), nothing held past its
time. Real sockets on 127.0.0.1; the clock is the test's."""

from __future__ import annotations

import math
import socket
from collections.abc import Iterator

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mavcontract.outbox import Outbox


@pytest.fixture
def pair() -> Iterator[tuple[socket.socket, socket.socket]]:
    tx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    rx = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    for s in (tx, rx):
        s.bind(("127.0.0.1", 0))
        s.settimeout(0.5)
    try:
        yield tx, rx
    finally:
        tx.close()
        rx.close()


def _received(rx: socket.socket) -> list[bytes]:
    got = []
    rx.settimeout(0.05)
    while True:
        try:
            got.append(rx.recv(65535))
        except TimeoutError:
            return got


@settings(max_examples=40, deadline=None)
@given(
    sizes=st.lists(st.integers(1, 400), max_size=40),
    max_bytes=st.integers(1, 1400),
)
def test_every_frame_arrives_in_order_within_the_size(sizes: list[int], max_bytes: int) -> None:
    with (
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx,
        socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx,
    ):
        tx.bind(("127.0.0.1", 0))
        rx.bind(("127.0.0.1", 0))
        box = Outbox(max_bytes=max_bytes, hold_s=math.inf)
        frames = [bytes([k % 256]) * n for k, n in enumerate(sizes)]
        for f in frames:
            box.add(tx, rx.getsockname(), f, 0.0)
        box.flush()
        datagrams = _received(rx)
    assert b"".join(datagrams) == b"".join(frames)
    assert box.datagrams == len(datagrams)
    for d in datagrams:  # only a frame larger than the limit makes a larger datagram
        assert len(d) <= max_bytes or len(d) in sizes


def test_a_frame_waits_at_most_hold_s(pair: tuple[socket.socket, socket.socket]) -> None:
    tx, rx = pair
    box = Outbox(hold_s=0.005)
    box.add(tx, rx.getsockname(), b"a", now=10.0)
    box.add(tx, rx.getsockname(), b"b", now=10.003)
    assert box.next_due() == box.due == pytest.approx(10.005)
    box.flush_due(10.004)  # not yet
    assert box.datagrams == 0
    box.flush_due(10.005)
    assert _received(rx) == [b"ab"]
    assert box.next_due() == box.due == math.inf


def test_flush_keeps_the_order_per_address(pair: tuple[socket.socket, socket.socket]) -> None:
    tx, rx = pair
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as other:
        other.bind(("127.0.0.1", 0))
        other.settimeout(0.5)
        box = Outbox(hold_s=1.0)
        box.add(tx, rx.getsockname(), b"stream1", 0.0)
        box.add(tx, other.getsockname(), b"elsewhere", 0.0)
        box.add(tx, rx.getsockname(), b"answer", 0.0)
        box.flush(rx.getsockname())
        assert _received(rx) == [b"stream1answer"]
        assert box.next_due() == pytest.approx(1.0)  # the other address still waits
        box.flush()
        assert _received(other) == [b"elsewhere"]


def test_a_gone_peer_costs_nothing(pair: tuple[socket.socket, socket.socket]) -> None:
    tx, rx = pair
    addr = rx.getsockname()
    rx.close()  # nobody listens: the ICMP error must not escape
    box = Outbox(hold_s=0.0)
    for _ in range(3):
        box.add(tx, addr, b"x", 0.0)
        box.flush_due(0.0)
    assert box.datagrams == 3
