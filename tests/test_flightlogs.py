"""The autopilot's own flight logs: one tlog per arming, served over LOG_REQUEST_*.

The node runs without sockets (as in tests/test_node.py, the vehicle in process);
the log server is also driven alone, by Hypothesis, with any field values.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Any

os.environ.setdefault("MAVLINK20", "1")

import pytest  # noqa: E402
from hypothesis import HealthCheck, given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402
from pymavlink.dialects.v20 import common as M  # noqa: E402
from test_node import ARM, PAPER, STATION, Bench  # noqa: E402

from autopilot.flightlogs import LOG_DIR, FlightLogs  # noqa: E402
from autopilot.link.logs import CHUNK, LOG_BURST, LogServer  # noqa: E402
from autopilot.node import AutopilotNode, AutopilotOptions  # noqa: E402
from autopilot.supervisor import Variant  # noqa: E402
from gcs.replay import logged_params, read_tlog  # noqa: E402

END = 0xFFFF
ALL = 0xFFFFFFFF


@pytest.fixture(scope="module")
def bench(tmp_path_factory: pytest.TempPathFactory) -> Bench:
    """One node with a state directory, aligned and ready to arm, shared by the tests
    (each starts by erasing the logs)."""
    state = tmp_path_factory.mktemp("state")
    b = Bench()
    opts = AutopilotOptions(PAPER, Variant.DUAL, None, gcs=["udpout:127.0.0.1:1"],
                            state_dir=state)  # fmt: skip
    b.node = AutopilotNode(opts, echo=b.lines.append)
    b.until(lambda: b.node.ap.estimator.aligned and b.node.guard.prearm(
        b.node.ap, True, b.node.hil.last_fix, b.node.gcs.missions, b.node.hil.charge) is None,
        3000, "pre-arm checks")  # fmt: skip
    b.state = state  # type: ignore[attr-defined]
    return b


def _fresh(b: Bench) -> Path:
    b.send(M.MAVLink_log_erase_message(1, 1))
    b.send(M.MAVLink_param_set_message(1, 1, b"LOG_MAX_FILES", *_int32(20)))
    return b.state / LOG_DIR  # type: ignore[attr-defined, no-any-return]


def _arming(b: Bench, steps: int = 150) -> None:
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    b.step(steps)
    assert b.command(ARM, 0) == M.MAV_RESULT_ACCEPTED  # on the ground, motors idle
    b.step(2)


def _drain(b: Bench, got: list[tuple[Any, Any]], kind: str, max_ticks: int = 2000) -> list[Any]:
    """Tick the node (wall time advancing) until the log server has nothing left to send."""
    msgs = [m for _, m in got if m.get_type() == kind]
    for _ in range(max_ticks):
        if not b.node.gcs.logs.busy:  # type: ignore[union-attr]
            break
        b.wall += 0.011
        msgs += [m for d, m in b.node.tick(b.wall) if m.get_type() == kind and d == STATION]
    return msgs


def _download(b: Bench, log_id: int, ofs: int = 0, count: int = ALL) -> bytes:
    got = b.send(M.MAVLink_log_request_data_message(1, 1, log_id, ofs, count))
    data = bytearray()
    for m in _drain(b, got, "LOG_DATA"):
        assert m.id == log_id and m.ofs == ofs + len(data) and m.count <= CHUNK
        data += bytes(m.data[: m.count])
    return bytes(data)


def _entries(b: Bench) -> list[Any]:
    got = b.send(M.MAVLink_log_request_list_message(1, 1, 0, END))
    return _drain(b, got, "LOG_ENTRY")


def test_an_arming_leaves_one_log_the_ground_downloads_whole(bench: Bench) -> None:
    b = bench
    logdir = _fresh(b)
    assert [(e.id, e.num_logs) for e in _entries(b)] == [(0, 0)]  # none yet: the empty entry
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    b.step(150)
    # while armed the log being written is not listed (its size still changes)
    assert [(e.id, e.num_logs) for e in _entries(b)] == [(0, 0)]
    assert b.command(ARM, 0) == M.MAV_RESULT_ACCEPTED
    b.step(2)
    files = sorted(logdir.iterdir())
    assert len(files) == 1
    on_disk = files[0].read_bytes()
    (entry,) = _entries(b)
    assert (entry.id, entry.num_logs, entry.last_log_num, entry.size) == (0, 1, 0, len(on_disk))
    assert abs(entry.time_utc - files[0].stat().st_mtime) < 600  # the arming's UTC second
    assert _download(b, 0) == on_disk
    # a part of it, from an odd offset, as a client re-requesting what it lost
    assert _download(b, 0, 1000, 500) == on_disk[1000:1500]
    # the log reads as a tlog: the parameters first, then what the ground stations got
    record = read_tlog(files[0])
    prm, _variant, from_log = logged_params(record)
    assert from_log and prm.p_th == PAPER.supervisor.p_th
    texts = [m.text for _, m in b.out if m.get_type() == "STATUSTEXT"]
    assert "armed" in texts and "disarmed" in texts
    assert record.messages > 150  # heartbeats, attitude, position... of 1.5 s armed


def test_erase_empties_the_list_and_only_the_last_n_logs_are_kept(bench: Bench) -> None:
    b = bench
    logdir = _fresh(b)
    b.send(M.MAVLink_param_set_message(1, 1, b"LOG_MAX_FILES", *_int32(2)))
    for _ in range(3):
        _arming(b, 20)
    seqs = sorted(int(p.stem) for p in logdir.iterdir())
    assert len(seqs) == 2 and seqs[1] == seqs[0] + 1  # the oldest went at the third arming
    entries = _entries(b)
    assert [(e.id, e.num_logs, e.last_log_num) for e in entries] == [(0, 2, 1), (1, 2, 1)]
    assert entries[0].time_utc <= entries[1].time_utc
    b.send(M.MAVLink_log_erase_message(1, 1))
    assert [(e.id, e.num_logs) for e in _entries(b)] == [(0, 0)]
    assert list(logdir.iterdir()) == []


def test_closing_an_armed_autopilot_keeps_its_log_whole(bench: Bench) -> None:
    b = bench  # the last test of the module: the node is closed at its end
    logdir = _fresh(b)
    assert b.command(ARM, 1) == M.MAV_RESULT_ACCEPTED
    b.step(120)
    b.node.close()  # what autopilot serve does on SIGINT / SIGTERM
    (path,) = logdir.iterdir()
    record = read_tlog(path)  # every record whole (a torn one would fail the coverage check)
    assert record.messages > 100
    assert "SW_P_TH" in record.params


def _int32(v: int) -> tuple[float, int]:
    import struct

    return struct.unpack("<f", struct.pack("<i", v))[0], M.MAV_PARAM_TYPE_INT32


# -- the log server alone, with any request fields --------------------------------
class _Peer:
    """The peer token (a runner gives (link, address))."""


@st.composite
def requests(draw: Any) -> Any:
    kind = draw(st.sampled_from(["list", "data", "data", "end", "erase"]))
    tgt = draw(st.sampled_from([0, 1, 1, 1, 2, 255]))
    u16, u32 = st.integers(0, 0xFFFF), st.integers(0, 0xFFFFFFFF)
    small = st.integers(0, 3000)
    if kind == "list":
        return M.MAVLink_log_request_list_message(tgt, 1, draw(u16 | st.integers(0, 4)),
                                                  draw(u16 | st.integers(0, 4)))  # fmt: skip
    if kind == "data":
        return M.MAVLink_log_request_data_message(
            tgt, 1, draw(st.integers(0, 4) | u16), draw(small | u32), draw(small | u32)
        )
    if kind == "end":
        return M.MAVLink_log_request_end_message(tgt, 1)
    return M.MAVLink_log_erase_message(tgt, 1)


def _wire(msg: Any) -> Any:
    return M.MAVLink(None).decode(bytearray(msg.pack(M.MAVLink(None, 255, 190))))


def _store(root: Path, sizes: list[int]) -> FlightLogs:
    logs = FlightLogs(root)
    root.mkdir(parents=True, exist_ok=True)
    for old in root.iterdir():
        old.unlink()
    for i, size in enumerate(sizes, start=1):
        (root / f"{i:06d}.tlog").write_bytes(bytes((i * 7 + k) % 251 for k in range(size)))
    return logs


@settings(max_examples=150, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.lists(st.integers(0, 700), max_size=3), st.lists(requests(), min_size=1, max_size=8))
def test_any_log_request_is_answered_sanely(tmp_path: Path, sizes: list[int],
                                            reqs: list[Any]) -> None:  # fmt: skip
    store = _store(tmp_path / "log", sizes)
    files = {i: e.path.read_bytes() for i, e in enumerate(store.entries())}
    server = LogServer(store, system_id=1)
    peer = _Peer()
    wall = 0.0
    for req in reqs:
        got = server.handle(_wire(req), peer, wall)
        for _ in range(200):  # a whole log is at most 8 bursts; 200 is "never ends"
            assert len(got) <= LOG_BURST
            for dest, m in got:
                assert dest is peer
                _check(M.MAVLink(None).decode(bytearray(m.pack(M.MAVLink(None)))), files)
            if not server.busy:
                break
            wall += 0.01
            got = server.tick(wall)
        assert not server.busy, "a request never finished"
        if req.get_type() == "LOG_ERASE" and req.target_system in (0, 1):
            files = {}
            assert store.entries() == []
    server.close()


def _check(m: Any, files: dict[int, bytes]) -> None:
    if m.get_type() == "LOG_ENTRY":
        assert m.num_logs == len(files)
        if files:
            assert m.id < m.num_logs and m.last_log_num == len(files) - 1
            assert m.size == len(files[m.id])
        else:
            assert m.id == 0 and m.size == 0
    else:
        assert m.get_type() == "LOG_DATA"
        assert m.id in files and m.count <= CHUNK
        data = files[m.id]
        assert m.ofs + m.count <= len(data) or m.count == 0
        assert bytes(m.data[: m.count]) == data[m.ofs : m.ofs + m.count]


# -- the log directory, with anything in it -----------------------------------------
NAMES = st.sampled_from(["000001.tlog", "000002.tlog", "000010.tlog", "1234567.tlog",
                         "00001.tlog", "000003.tlog.part", "notes.txt", "x.tlog",
                         "000004.TLOG"])  # fmt: skip


@settings(max_examples=80, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.dictionaries(NAMES, st.binary(max_size=40) | st.none(), max_size=6))
def test_the_log_list_reads_any_directory(tmp_path: Path, files: dict[str, bytes | None]) -> None:
    root = tmp_path / "log"
    if root.exists():
        for old in root.iterdir():
            old.rmdir() if old.is_dir() else old.unlink()
    root.mkdir(exist_ok=True)
    for name, content in files.items():
        if content is None:
            (root / name).mkdir()  # a directory with a log's name is not a log
        else:
            (root / name).write_bytes(content)
    logs = FlightLogs(root)
    entries = logs.entries()
    ours = sorted((int(n.split(".")[0]), n) for n, c in files.items()
                  if c is not None and n.endswith(".tlog") and n[:-5].isdigit()
                  and len(n) >= 11)  # fmt: skip
    assert [(e.seq, e.path.name) for e in entries] == ours
    for e in entries:
        assert e.size == len(files[e.path.name] or b"")
        assert 0 <= e.time_utc <= 0xFFFFFFFF
    # a new log never reuses a number: one above the highest name there (a log or not)
    taken = [int(n[:-5]) for n in files if n.endswith(".tlog") and n[:-5].isdigit()
             and len(n) >= 11]  # fmt: skip
    logs.start(0.0, keep=1)
    assert logs.current is not None
    assert int(logs.current.stem) == max(taken, default=0) + 1
    logs.stop()
    assert [e.path for e in logs.entries()] == [logs.directory / logs_name(taken)]  # keep=1


def logs_name(taken: list[int]) -> str:
    return f"{max(taken, default=0) + 1:06d}.tlog"


# -- the ground's client against the log server, through a lossy, noisy link --------
class _Link:
    """A pymavlink-like connection whose vehicle is a LogServer in process: what the
    client sends is handled, what the server sends comes back through ``recv_match``;
    the first messages may be dropped, and junk LOG_* messages mixed in."""

    target_system, target_component = 1, 1

    def __init__(self, server: LogServer, drops: list[bool], junk: list[Any]) -> None:
        self.server, self.drops, self.junk = server, list(drops), list(junk)
        self.wall = 0.0
        self.queue: list[Any] = []
        self.mav = self
        self.sent = 0

    def _in(self, msg: Any) -> None:
        self.queue += [m for _, m in self.server.handle(_wire(msg), "peer", self.wall)]

    def log_request_list_send(self, *a: int) -> None:
        self._in(M.MAVLink_log_request_list_message(*a))

    def log_request_data_send(self, *a: int) -> None:
        self._in(M.MAVLink_log_request_data_message(*a))

    def log_request_end_send(self, *a: int) -> None:
        self._in(M.MAVLink_log_request_end_message(*a))

    def recv_match(self, type: Any, blocking: bool, timeout: float) -> Any:  # noqa: A002
        while True:
            if not self.queue:
                self.wall += 0.01
                self.queue += [m for _, m in self.server.tick(self.wall)]
            if self.junk and (not self.queue or self.sent % 3 == 0):
                self.queue.insert(0, self.junk.pop())
            if not self.queue:
                return None  # silence: the client asks again
            m = _wire(self.queue.pop(0))
            self.sent += 1
            if self.drops and self.drops.pop(0):
                continue
            if m.get_type() == type:
                return m


JUNK = st.one_of(
    st.builds(M.MAVLink_log_data_message, st.integers(0, 3), st.integers(0, 2000),
              st.integers(0, 255), st.lists(st.integers(0, 255), min_size=90, max_size=90)),
    st.builds(M.MAVLink_log_entry_message, st.integers(0, 5), st.integers(0, 5),
              st.integers(0, 5), st.integers(0, 2**32 - 1), st.integers(0, 5000)),
)  # fmt: skip


@settings(max_examples=60, deadline=None, derandomize=True, database=None,
          suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip
@given(st.lists(st.integers(0, 1000), min_size=1, max_size=3),
       st.lists(st.booleans(), max_size=60), st.lists(JUNK, max_size=4))  # fmt: skip
def test_the_ground_client_gets_every_byte_through_losses_and_junk(
    tmp_path: Path, sizes: list[int], drops: list[bool], junk: list[Any]
) -> None:
    from gcs.link import LinkError
    from gcs.logs import download_log, list_logs

    store = _store(tmp_path / "log", sizes)
    link = _Link(LogServer(store, system_id=1), drops, junk)
    try:
        entries = list_logs(link, timeout_s=2.0)
    except LinkError:  # junk claiming more logs than there are: no whole list, said so
        assert junk
        return
    if [e.size for e in entries] != sizes:
        assert junk  # a junk LOG_ENTRY taken for a real one; never without junk
        return
    for e in entries:
        out = tmp_path / f"dl{e.id}.tlog"
        out.unlink(missing_ok=True)
        try:
            download_log(link, e, out, timeout_s=2.0)
        except LinkError:
            raise AssertionError("the download never finished") from None
        got = out.read_bytes()
        want = store.entries()[e.id].path.read_bytes()
        assert got == want or junk, "bytes differ without junk on the link"
