"""Start the SITL: the vehicle process and the autopilot process, wired together.

``Sitl`` starts ``sim serve`` on an ephemeral (or given) UDP port, reads the
port it bound from its first line, starts ``autopilot serve`` pointed at it,
and streams both processes' lines. It stops both (SIGINT, then SIGTERM, then
SIGKILL, each with a timeout) when asked, when either dies, or on exit from a
``with`` block. Used by ``gcs sitl`` and by the tests, so the tests exercise
the launcher people use.
"""

from __future__ import annotations

import functools
import math
import queue
import re
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from mavcontract.presets import get_preset
from mavcontract.trajectory import make_trajectory

__all__ = ["Sitl", "SitlConfig"]

PORT_LINE = re.compile(r"vehicle on udpin:([\d.]+):(\d+)")


@dataclass
class SitlConfig:
    """Options shared by ``gcs sitl`` and the tests."""

    fly: str = "T2"
    law: str = "switched"
    preset: str = "paper"
    scenario: str | None = None  # default: the trajectory's own (T3 -> gust)
    seed: int = 0
    speed: str = "1"
    noise: str = "mems"
    sim_port: int = 0  # 0: ephemeral
    gcs: list[str] = field(default_factory=lambda: ["udpout:127.0.0.1:14550",
                                                    "udpout:127.0.0.1:14540"])  # fmt: skip
    duration_s: float | None = None  # sim time; default the reference plus 2 s
    give_up_s: float = 10.0
    sim_log: Path | None = None
    autopilot_log: Path | None = None
    home: str | None = None
    # the autopilot's --sim link; default straight to the vehicle (tests: via a fault proxy)
    autopilot_sim: str | None = None
    autopilot_args: list[str] = field(default_factory=list)  # more options (--signing-key...)
    battery_wh: float | None = None  # vehicle battery capacity (None: the preset's)
    state_dir: Path | None = None  # where the autopilot persists parameters and the mission


class Sitl:
    """The two SITL processes. Use as a context manager; iterate :meth:`lines`."""

    def __init__(self, cfg: SitlConfig) -> None:
        self.cfg = cfg
        self.lines_q: queue.Queue[tuple[str, str]] = queue.Queue()
        self.procs: dict[str, subprocess.Popen[str]] = {}
        self.sim_port: int | None = None
        self.all_lines: list[tuple[str, str]] = []

    # -- start / stop ---------------------------------------------------------
    def start(self, timeout_s: float = 60.0) -> None:
        cfg = self.cfg
        sim_cmd = [
            sys.executable, "-m", "sim.cli", "serve",
            "--connect", f"udpin:127.0.0.1:{cfg.sim_port}", "--speed", cfg.speed,
            "--seed", str(cfg.seed), "--noise", cfg.noise, "--give-up", repr(cfg.give_up_s),
        ]  # fmt: skip
        if cfg.fly.lower() == "none":  # on the ground at home, for a ground station to fly
            duration = cfg.duration_s if cfg.duration_s is not None else math.inf
            sim_cmd += ["--scenario", (cfg.scenario or "calm")]
        else:
            run_in = get_preset(cfg.preset).estimator.align_s
            traj = make_trajectory(cfg.fly)
            duration = cfg.duration_s if cfg.duration_s is not None else (
                run_in + traj.duration_s + 2.0)  # fmt: skip
            sim_cmd += ["--scenario", cfg.scenario or traj.name, "--start-on", traj.name,
                        "--run-in", repr(run_in)]  # fmt: skip
        if math.isfinite(duration):
            sim_cmd += ["--duration", repr(duration)]
        if cfg.sim_log:
            sim_cmd += ["--log", str(cfg.sim_log)]
        if cfg.home:
            sim_cmd += ["--home", cfg.home]
        if cfg.battery_wh is not None:
            sim_cmd += ["--battery-wh", repr(cfg.battery_wh)]
        self._spawn("sim", sim_cmd)
        deadline = time.monotonic() + timeout_s
        while self.sim_port is None:
            name, line = self._next(deadline - time.monotonic())
            if name == "sim" and (m := PORT_LINE.search(line)):
                self.sim_port = int(m.group(2))
            if name == "" and self.dead():
                raise RuntimeError(f"the vehicle process exited: {self.exit_codes()}")
            if time.monotonic() > deadline:
                raise TimeoutError("the vehicle process did not report its port")
        ap_cmd = [
            sys.executable, "-m", "autopilot.cli", "serve",
            "--sim", cfg.autopilot_sim or f"udpout:127.0.0.1:{self.sim_port}",
            "--fly", cfg.fly, "--law", cfg.law, "--preset", cfg.preset, "--noise", cfg.noise,
            "--speed", cfg.speed,
        ]  # fmt: skip
        if cfg.gcs:
            for url in cfg.gcs:
                ap_cmd += ["--gcs", url]
        else:
            ap_cmd.append("--no-gcs")
        if cfg.autopilot_log:
            ap_cmd += ["--log", str(cfg.autopilot_log)]
        if cfg.home:
            ap_cmd += ["--home", cfg.home]
        if cfg.state_dir is not None:
            ap_cmd += ["--state-dir", str(cfg.state_dir)]
        self._spawn("autopilot", ap_cmd + cfg.autopilot_args)

    def _spawn(self, name: str, cmd: list[str]) -> None:
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        self.procs[name] = proc

        def pump() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                self.lines_q.put((name, line.rstrip("\n")))
            self.lines_q.put(("", f"{name} exited"))

        threading.Thread(target=pump, daemon=True).start()

    def _next(self, timeout_s: float) -> tuple[str, str]:
        try:
            item = self.lines_q.get(timeout=max(0.01, timeout_s))
        except queue.Empty:
            return "", ""
        self.all_lines.append(item)
        return item

    def stop(self, name: str | None = None, timeout_s: float = 5.0) -> None:
        """Stop one process (or both): SIGINT, then SIGTERM, then SIGKILL."""
        for key in [name] if name else list(self.procs):
            proc = self.procs.get(key)
            if proc is None or proc.poll() is not None:
                continue
            interrupt = functools.partial(proc.send_signal, signal.SIGINT)
            for send in (interrupt, proc.terminate, proc.kill):
                send()
                try:
                    proc.wait(timeout=timeout_s)
                    break
                except subprocess.TimeoutExpired:
                    continue

    def kill(self, name: str) -> None:
        """Kill a process outright (tests: a crash)."""
        proc = self.procs[name]
        proc.kill()
        proc.wait(timeout=10)

    def __enter__(self) -> Sitl:
        self.start()
        return self

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:  # fmt: skip
        self.stop()

    # -- watching --------------------------------------------------------------
    def dead(self) -> list[str]:
        """Names of processes that have exited."""
        return [n for n, p in self.procs.items() if p.poll() is not None]

    def exit_codes(self) -> dict[str, int | None]:
        return {n: p.poll() for n, p in self.procs.items()}

    def lines(self, timeout_s: float) -> Iterator[tuple[str, str]]:
        """(process, line) as they come, until one exits or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            name, line = self._next(min(0.2, deadline - time.monotonic()))
            if name:
                yield name, line
            elif self.dead() and self.lines_q.empty():
                return

    def wait_for(self, name: str, text: str, timeout_s: float) -> bool:
        """Read lines until one from ``name`` contains ``text`` (True) or time runs out."""
        deadline = time.monotonic() + timeout_s
        if any(n == name and text in line for n, line in self.all_lines):
            return True
        while time.monotonic() < deadline:
            got, line = self._next(min(0.2, deadline - time.monotonic()))
            if got == name and text in line:
                return True
        return False

    def wait(self, name: str, timeout_s: float) -> int:
        """Wait for one process to exit (draining output); its exit code."""
        deadline = time.monotonic() + timeout_s
        proc = self.procs[name]
        while proc.poll() is None and time.monotonic() < deadline:
            self._next(0.1)
        if proc.poll() is None:
            raise TimeoutError(f"{name} still running after {timeout_s} s")
        while not self.lines_q.empty():
            self._next(0.01)
        return int(proc.returncode)

    def text(self, name: str) -> str:
        return "\n".join(line for n, line in self.all_lines if n == name)
