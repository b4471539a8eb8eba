"""``gcs fly T3 --web`` and ``gcs replay --web`` in a real browser (headless Chromium).

``gcs fly T3 --web --connect`` flies the SITL ``gcs fly`` would start (the
test starts it, with more patience for a loaded machine: :func:`patient_sitl`).
The page is opened as soon as ``gcs fly`` prints its URL, before the vehicle
flies, so everything it shows arrived live. The checks read the page's own
Bokeh models back (the data sources and threshold lines by name, see
:mod:`gcs.web.page`): the law band holds a switch, P went above the P_th line,
the track has points. A second tab opened after the flight shows it whole
(the page picks the flight up). The flight's tlog is then replayed with
``--web --what-if``: the what-if band is there and the time slider narrows
the window. ``WEBVIEW_SCREENSHOT=docs/webview.png`` keeps the live page's
screenshot (the README's picture).

Without a browser the tests skip, except under CI (``CI=true``): there they
fail, since ``.ci/run`` installs Debian's ``chromium``.
"""

from __future__ import annotations

import os
import queue
import re
import shutil
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest
from chromium import Chromium, find_chromium

GCS = [sys.executable, "-m", "gcs.cli"]
URL = re.compile(r"web view: (http://127\.0\.0\.1:\d+/)$")
FLIGHT_S = 400.0  # a first run compiles the kernels (about a minute), then T3 at --speed max

#: what the page holds, read from its Bokeh document (null until BokehJS has it)
STATE_JS = """(() => {
  if (typeof Bokeh === "undefined" || Bokeh.documents.length === 0) return null;
  const doc = Bokeh.documents[0];
  const col = (source, name) => {
    const s = doc.get_model_by_name(source);
    return s === null ? null : Array.from(s.data[name] ?? []);
  };
  const at = (name) => {
    const m = doc.get_model_by_name(name);
    return m === null ? null : m.location;
  };
  const slider = doc.get_model_by_name("slider");
  return {
    law: col("law", "value"), events: col("events", "kind"), p: col("p", "P"),
    track: col("track", "north"), reference: col("reference", "north"),
    what_if: col("what_if", "kind"), what_if_law: col("what_if_law", "value"),
    window_t: col("window", "north"),
    p_th: at("p_th"), p_back: at("p_back"), psi_high: at("psi_high"),
    status: doc.get_model_by_name("status").text,
    slider: slider === null ? null : {start: slider.start, end: slider.end},
  };
})()"""


@pytest.fixture(scope="module")
def browser() -> Iterator[Chromium]:
    binary = find_chromium()
    if binary is None:
        message = "no chromium: apt-get install chromium (.ci/run does)"
        if os.environ.get("CI"):
            pytest.fail(message)
        pytest.skip(message)
    with Chromium(binary) as chromium:
        yield chromium


class Gcs:
    """A ``gcs`` command that serves a page: its lines as they come, stopped with Ctrl-C.

    It runs in a process group of its own (with the SITL it starts), so :meth:`stop`
    ends all of it, whatever state a failed test left it in."""

    def __init__(self, *args: str) -> None:
        self.proc = subprocess.Popen(
            [*GCS, *args], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True,
            bufsize=1, start_new_session=True,
        )  # fmt: skip
        self.lines: list[str] = []
        self._q: queue.Queue[str] = queue.Queue()
        self._pump_thread = threading.Thread(target=self._pump, daemon=True)
        self._pump_thread.start()

    def _pump(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self._q.put(line.rstrip("\n"))

    def wait_for(self, pattern: re.Pattern[str] | str, timeout_s: float) -> re.Match[str]:
        """The first line (from now on, or seen before) matching ``pattern``."""
        rx = re.compile(pattern) if isinstance(pattern, str) else pattern
        for line in self.lines:
            if m := rx.search(line):
                return m
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            try:
                line = self._q.get(timeout=0.2)
            except queue.Empty:
                if self.proc.poll() is not None and self._q.empty():
                    break
                continue
            self.lines.append(line)
            if m := rx.search(line):
                return m
        raise AssertionError(f"no line matching {rx.pattern!r}:\n" + "\n".join(self.lines[-40:]))

    def interrupt(self) -> int:
        """Ctrl-C (the page stays up until then); the exit code, every line read."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
        try:
            code = self.proc.wait(timeout=30)
        finally:
            self.stop()
        self._pump_thread.join(timeout=10)
        while not self._q.empty():
            self.lines.append(self._q.get())
        return code

    def stop(self) -> None:
        """Ctrl-C to the whole group (gcs stops its SITL), then SIGKILL to what is left."""
        for sig, wait_s in ((signal.SIGINT, 20.0), (signal.SIGKILL, 10.0)):
            try:
                os.killpg(self.proc.pid, sig)
            except ProcessLookupError:
                return  # the group is gone
            end = time.monotonic() + wait_s
            while time.monotonic() < end:
                try:
                    os.killpg(self.proc.pid, 0)
                except ProcessLookupError:
                    return
                self.proc.poll()
                time.sleep(0.2)


def page_state(browser: Chromium, until: Any, timeout_s: float) -> dict[str, Any]:
    """Poll the page until ``until(state)`` holds; the state (the last one on a timeout)."""
    end = time.monotonic() + timeout_s
    state: dict[str, Any] | None = None
    while time.monotonic() < end:
        state = browser.evaluate(STATE_JS)
        if state is not None and until(state):
            return state
        time.sleep(0.5)
    raise AssertionError(f"the page never showed it within {timeout_s:g} s: {state}")


def switched(state: dict[str, Any]) -> bool:
    return "switch" in (state["events"] or []) and {0.0, 1.0} <= set(state["law"] or [])


def patient_sitl(port: int, **kw: Any) -> Any:
    """The SITL ``gcs fly`` starts (T3's gust), sending to ``port``, with room for a loaded
    machine: the vehicle gives up after ``give_up_s`` wall seconds without a datagram from
    the autopilot (default 10); 200 s here, so the page test is never ended by it first."""
    from gcs.sitl import Sitl, SitlConfig

    cfg = {"fly": "none", "scenario": "T3", "speed": "max", "give_up_s": 200.0} | kw
    return Sitl(SitlConfig(gcs=[f"udpout:127.0.0.1:{port}"], **cfg))


@pytest.fixture(scope="module")
def flight(
    tmp_path_factory: pytest.TempPathFactory, browser: Chromium, free_udp_port: Any
) -> Iterator[dict[str, Any]]:
    """T3 flown by ``gcs fly --web``, the page open from before the takeoff."""
    tlog = tmp_path_factory.mktemp("web") / "t3.tlog"
    port = free_udp_port()
    with patient_sitl(port):
        gcs = Gcs("fly", "T3", "--web", "--web-port", "0", "--tlog", str(tlog),
                  "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "300")  # fmt: skip
        try:
            url = gcs.wait_for(URL, 60.0).group(1)
            browser.open(url)
            early = page_state(browser, lambda s: True, 30.0)  # BokehJS up, the document in
            gcs.wait_for("armed, AUTO.MISSION", FLIGHT_S)
            live = page_state(browser, switched, FLIGHT_S)
            gcs.wait_for("stays up until Ctrl-C", FLIGHT_S)
            shot = Path(os.environ.get("WEBVIEW_SCREENSHOT", tlog.with_suffix(".png")))
            time.sleep(1.0)  # the last 100 ms refresh
            browser.open(url)  # a new tab: the flight as the buffers hold it
            reopened = page_state(browser, switched, 30.0)
            time.sleep(1.0)  # BokehJS draws after the document is in
            browser.screenshot(shot)
            code = gcs.interrupt()
        finally:
            gcs.stop()
    yield {"early": early, "live": live, "reopened": reopened, "tlog": tlog, "code": code,
           "lines": gcs.lines, "shot": shot}  # fmt: skip


def test_live_page_shows_the_switch_the_threshold_crossing_and_the_track(
    flight: dict[str, Any],
) -> None:
    assert flight["code"] == 0, "\n".join(flight["lines"][-30:])
    assert any(line.startswith("event: switch ") for line in flight["lines"])
    early, live = flight["early"], flight["live"]
    assert len(early["track"] or []) < len(live["track"])  # it arrived while the page was open
    # the law band: an Euler run and a geometric run, and the switch marker
    assert live["law"][0] == 0.0 and 1.0 in live["law"]
    assert "switch" in live["events"]
    # P went above the P_th line the page draws (the vehicle's own SW_P_TH)
    assert live["p_th"] > 0.0 and live["p_back"] < live["p_th"]
    assert max(live["p"]) > live["p_th"]
    assert "(vehicle)" in live["status"]
    assert len(live["track"]) > 10 and len(live["reference"]) > 10


def test_reopened_page_picks_the_flight_up(flight: dict[str, Any]) -> None:
    live, again = flight["live"], flight["reopened"]
    assert len(again["track"]) >= len(live["track"])
    assert again["events"][: len(live["events"])] == live["events"]
    assert "switch_back" in again["events"]  # the flight went on after the live check
    assert again["law"][-1] == 0.0  # back to Euler at the end
    assert flight["shot"].stat().st_size > 10_000


def test_replay_page_has_the_what_if_band_and_a_time_slider(
    flight: dict[str, Any], browser: Chromium
) -> None:
    gcs = Gcs("replay", str(flight["tlog"]), "--web", "--web-port", "0", "--what-if", "P_th=0.5")
    try:
        url = gcs.wait_for(URL, 60.0).group(1)
        gcs.wait_for("stays up until Ctrl-C", 120.0)
        browser.open(url)
        state = page_state(browser, lambda s: bool(s["what_if"]), 30.0)
        assert "switch" in state["what_if"] and {0.0, 1.0} <= set(state["what_if_law"])
        assert switched(state) and max(state["p"]) > state["p_th"]
        lo, hi = state["slider"]["start"], state["slider"]["end"]
        assert hi > lo + 20.0
        assert state["window_t"] is not None and len(state["window_t"]) == len(state["track"])
        mid = (lo + hi) / 2
        browser.evaluate(f'Bokeh.documents[0].get_model_by_name("slider").value = [{lo}, {mid}]')
        narrowed = page_state(browser, lambda s: 0 < len(s["window_t"]) < len(s["track"]), 30.0)
        assert len(narrowed["window_t"]) < 0.75 * len(narrowed["track"])
        assert gcs.interrupt() == 0
    finally:
        gcs.stop()


def test_web_port_taken_is_one_line_and_exit_2(tmp_path: Path) -> None:
    import socket

    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        tlog = tmp_path / "none.tlog"
        shutil.copyfile(__file__, tlog)  # never read: the port is checked first
        out = subprocess.run(
            [*GCS, "replay", str(tlog), "--web", "--web-port", str(port)],
            capture_output=True,
            text=True,
            timeout=60,
        )
    assert out.returncode == 2, out.stderr
    assert "--web-port" in out.stderr and "Traceback" not in out.stderr


def test_watch_page_follows_a_vehicle_it_only_listens_to(
    browser: Chromium, free_udp_port: Any
) -> None:
    """``gcs watch --web`` beside a SITL flying T3 by itself: no SUP, no SW_* asked for,
    so P comes from the 10 Hz NAMED_VALUE_FLOAT and the thresholds are the defaults."""
    port = free_udp_port()
    gcs = Gcs("watch", "--web", "--web-port", "0", "--plain",
              "--connect", f"udpin:127.0.0.1:{port}", "--timeout", "300")  # fmt: skip
    try:
        with patient_sitl(port, fly="T3", scenario=None) as sitl:
            url = gcs.wait_for(URL, FLIGHT_S).group(1)
            browser.open(url)
            page_state(browser, lambda s: switched(s) or bool(sitl.dead()), FLIGHT_S)
            sitl.wait("sim", FLIGHT_S)  # the flight to its end (and its lines read)
            time.sleep(1.0)  # the page's last refresh
            state = browser.evaluate(STATE_JS)
            assert switched(state), f"no switch on the page: {state}\n{sitl.text('sim')[-3000:]}"
        assert max(state["p"]) > state["p_th"] and "(defaults)" in state["status"]
        assert len(state["track"]) > 10 and len(state["reference"]) > 10
        assert gcs.interrupt() == 0
        assert any("vehicle: switch t=" in line for line in gcs.lines)  # the plain lines too
    finally:
        gcs.stop()
