"""Start the SITL: the vehicle process and the autopilot process, wired together.

``Sitl`` starts ``sim serve`` and ``autopilot serve`` at once: the vehicle's
port is known in advance (instance N's 4560 + N, a given port, or a free
one picked here), so neither waits for the other's start-up. It streams
both processes' lines and stops both (SIGCONT, SIGINT, then SIGTERM, then
SIGKILL, each with a timeout) when asked or on exit from a ``with`` block.
Both run on one CPU once started (:mod:`gcs.cpus`: lockstep alternates them).

Supervision: :meth:`Sitl.supervise` makes the death of either child raise
:class:`ChildExited` in the main thread at once (SIGCHLD), whatever it is
waiting on (a socket, a mission upload), so ``gcs fly`` and ``gcs sitl``
name the process that died and its exit code instead of waiting on a
vehicle that will never land. :meth:`Sitl.lines` ends when a child's output
ends (it exited). Used by ``gcs sitl``, ``gcs fly`` and the tests, so the
tests exercise the launcher people use.
"""

from __future__ import annotations

import contextlib
import math
import os
import queue
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

from gcs.cpus import choose_cpu
from mavcontract.instances import GCS_PORT, api_port, sim_port, system_id
from mavcontract.presets import get_preset
from mavcontract.trajectory import make_trajectory
from mavcontract.udp import check_free, free_port

__all__ = ["ChildExited", "Sitl", "SitlConfig"]

ROLES = {"sim": "the vehicle (sim serve)", "autopilot": "the autopilot (autopilot serve)"}


@dataclass
class SitlConfig:
    """Options shared by ``gcs sitl``, ``gcs fly`` and the tests."""

    fly: str = "T2"
    law: str = "switched"
    preset: str = "paper"
    scenario: str | None = None  # default: the trajectory's own (T3 -> gust)
    seed: int = 0
    speed: str = "1"
    noise: str = "mems"
    instance: int = 0  # PX4's numbering: system id N + 1 (and the default ports)
    sim_port: int = 0  # the vehicle's UDP port; 0: a free one
    gcs: list[str] | None = None  # the autopilot's ground links; None: the instance's
    duration_s: float | None = None  # sim time; default the reference plus 2 s
    give_up_s: float = 10.0  # wall seconds the vehicle waits for a silent autopilot
    sim_log: Path | None = None
    autopilot_log: Path | None = None
    home: str | None = None
    # the autopilot's --sim link; default straight to the vehicle (tests: via a fault proxy)
    autopilot_sim: str | None = None
    autopilot_args: list[str] = field(default_factory=list)  # more options (--signing-key...)
    battery_wh: float | None = None  # vehicle battery capacity (None: the preset's)
    state_dir: Path | None = None  # where the autopilot persists parameters and the mission
    cpu: str = "auto"  # the CPU both processes share: auto, any or a number (gcs.cpus)

    @classmethod
    def for_instance(cls, n: int, **kw: object) -> SitlConfig:
        """Instance ``n`` as PX4 lays it out: vehicle on 4560 + n, ground links to
        14550 and 14540 + n."""
        return cls(instance=n, sim_port=sim_port(n), **kw)  # type: ignore[arg-type]

    @property
    def gcs_links(self) -> list[str]:
        if self.gcs is not None:
            return self.gcs
        return [f"udpout:127.0.0.1:{GCS_PORT}", f"udpout:127.0.0.1:{api_port(self.instance)}"]


class ChildExited(RuntimeError):
    """One SITL process exited while the other was needed."""

    def __init__(self, name: str, code: int) -> None:
        super().__init__(f"{ROLES.get(name, name)} exited with code {code}")
        self.name, self.code = name, code


def _exit_code(pid: int) -> int | None:
    """The exit code of child ``pid`` if it has exited (negative: killed by that signal),
    else None; it stays a zombie for ``Popen`` to reap. No locks: safe in a signal handler."""
    try:
        info = os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT)
    except ChildProcessError:  # reaped already
        return None
    if info is None or info.si_pid == 0:
        return None
    return info.si_status if info.si_code == os.CLD_EXITED else -info.si_status


class Sitl:
    """The two SITL processes. Use as a context manager; iterate :meth:`lines`.

    ``echo(name, line)``, if given, sees every line as it comes (from a reader thread).
    """

    def __init__(self, cfg: SitlConfig, echo: Callable[[str, str], None] | None = None) -> None:
        self.cfg = cfg
        self.echo = echo
        self.lines_q: queue.Queue[tuple[str, str]] = queue.Queue()
        self.procs: dict[str, subprocess.Popen[str]] = {}
        self.sim_port: int | None = None
        self.all_lines: list[tuple[str, str]] = []
        self.ended: list[str] = []  # children whose output ended (exited), in order
        self._supervising = False
        self.cpu: int | None = None  # the CPU both run on once started (None: the OS's)

    # -- start / stop ---------------------------------------------------------
    def start(self) -> None:
        """Start both processes (PortInUse if the vehicle's port is bound already)."""
        cfg = self.cfg
        if cfg.sim_port:
            check_free(cfg.sim_port)
        self.sim_port = cfg.sim_port or free_port()
        self.cpu = choose_cpu(cfg.cpu)
        self._spawn("sim", self._sim_command(self.sim_port))
        self._spawn("autopilot", self._autopilot_command(self.sim_port))

    def _sim_command(self, port: int) -> list[str]:
        cfg = self.cfg
        cmd = [
            sys.executable, "-m", "sim.cli", "serve",
            "--connect", f"udpin:127.0.0.1:{port}", "--speed", cfg.speed,
            "--seed", str(cfg.seed), "--noise", cfg.noise, "--give-up", repr(cfg.give_up_s),
        ]  # fmt: skip
        if cfg.fly.lower() == "none":  # on the ground at home, for a ground station to fly
            duration = cfg.duration_s if cfg.duration_s is not None else math.inf
            cmd += ["--scenario", (cfg.scenario or "calm")]
        else:
            run_in = get_preset(cfg.preset).estimator.align_s
            traj = make_trajectory(cfg.fly)
            duration = cfg.duration_s if cfg.duration_s is not None else (
                run_in + traj.duration_s + 2.0)  # fmt: skip
            cmd += ["--scenario", cfg.scenario or traj.name, "--start-on", traj.name,
                    "--run-in", repr(run_in)]  # fmt: skip
        if math.isfinite(duration):
            cmd += ["--duration", repr(duration)]
        if cfg.sim_log:
            cmd += ["--log", str(cfg.sim_log)]
        if cfg.home:
            cmd += ["--home", cfg.home]
        if cfg.battery_wh is not None:
            cmd += ["--battery-wh", repr(cfg.battery_wh)]
        return cmd + self._cpu_args

    def _autopilot_command(self, port: int) -> list[str]:
        cfg = self.cfg
        cmd = [
            sys.executable, "-m", "autopilot.cli", "serve", "--instance", str(cfg.instance),
            "--sim", cfg.autopilot_sim or f"udpout:127.0.0.1:{port}",
            "--fly", cfg.fly, "--law", cfg.law, "--preset", cfg.preset, "--noise", cfg.noise,
            "--speed", cfg.speed,
        ]  # fmt: skip
        links = cfg.gcs_links
        cmd += [a for url in links for a in ("--gcs", url)] if links else ["--no-gcs"]
        if cfg.autopilot_log:
            cmd += ["--log", str(cfg.autopilot_log)]
        if cfg.home:
            cmd += ["--home", cfg.home]
        if cfg.state_dir is not None:
            cmd += ["--state-dir", str(cfg.state_dir)]
        return cmd + self._cpu_args + cfg.autopilot_args

    @property
    def _cpu_args(self) -> list[str]:
        return [] if self.cpu is None else ["--cpu", str(self.cpu)]

    @property
    def system_id(self) -> int:
        return system_id(self.cfg.instance)

    def _spawn(self, name: str, cmd: list[str]) -> None:
        proc = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, bufsize=1
        )
        self.procs[name] = proc

        def pump() -> None:
            assert proc.stdout is not None
            for line in proc.stdout:
                if self.echo is not None:
                    self.echo(name, line.rstrip("\n"))
                self.lines_q.put((name, line.rstrip("\n")))
            self.lines_q.put(("", name))  # its output ended: it exited

        threading.Thread(target=pump, daemon=True).start()

    def _next(self, timeout_s: float) -> tuple[str, str]:
        """The next line ("", "" on timeout; "", name when that child's output ended)."""
        try:
            item = self.lines_q.get(timeout=max(0.001, timeout_s))
        except queue.Empty:
            return "", ""
        if item[0]:
            self.all_lines.append(item)
        else:
            self.ended.append(item[1])
            with contextlib.suppress(subprocess.TimeoutExpired):
                self.procs[item[1]].wait(timeout=1.0)
        return item

    def stop(self, name: str | None = None, timeout_s: float = 5.0) -> None:
        """Stop one process (or both, together): SIGCONT (a paused one), SIGINT, then
        SIGTERM, then SIGKILL, each waited for ``timeout_s``."""
        if name is None:
            self._supervising = False
        procs = [p for k, p in self.procs.items() if name in (None, k) and p.poll() is None]
        for sig in (signal.SIGINT, signal.SIGTERM, signal.SIGKILL):
            for proc in procs:
                with contextlib.suppress(OSError):
                    proc.send_signal(signal.SIGCONT)
                    proc.send_signal(sig)
            deadline = time.monotonic() + timeout_s
            for proc in procs:
                with contextlib.suppress(subprocess.TimeoutExpired):
                    proc.wait(timeout=max(0.0, deadline - time.monotonic()))
            procs = [p for p in procs if p.poll() is None]
            if not procs:
                return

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

    # -- supervision -----------------------------------------------------------
    @contextlib.contextmanager
    def supervise(self) -> Iterator[None]:
        """Within the block, a child's exit raises :class:`ChildExited` at once in this
        (the main) thread; :meth:`stop` of both ends it first."""
        self._supervising = True

        def on_child(signum: int, frame: object) -> None:
            if not self._supervising:
                return
            for name, proc in self.procs.items():
                code = _exit_code(proc.pid)
                if code is not None:
                    self._supervising = False
                    raise ChildExited(name, code)

        before = signal.signal(signal.SIGCHLD, on_child)
        try:
            on_child(signal.SIGCHLD, None)  # one that died before the handler was in
            yield
        finally:
            self._supervising = False
            signal.signal(signal.SIGCHLD, before)

    def last_lines(self, name: str, n: int = 5, wait_s: float = 1.0) -> list[str]:
        """The last ``n`` lines ``name`` printed, once its output has ended (what it
        said before it died)."""
        deadline = time.monotonic() + wait_s
        while name not in self.ended and time.monotonic() < deadline:
            self._next(deadline - time.monotonic())
        return [line for who, line in self.all_lines if who == name][-n:]

    # -- watching --------------------------------------------------------------
    def dead(self) -> list[str]:
        """Names of processes that have exited."""
        return [n for n, p in self.procs.items() if p.poll() is not None]

    def exit_codes(self) -> dict[str, int | None]:
        return {n: p.poll() for n, p in self.procs.items()}

    def lines(self, timeout_s: float) -> Iterator[tuple[str, str]]:
        """(process, line) as they come, until one exits or ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        if self.ended or self.dead():
            deadline = min(deadline, time.monotonic() + 0.2)  # what is left in the pipes
        while time.monotonic() < deadline:
            name, line = self._next(min(0.2, deadline - time.monotonic()))
            if name:
                yield name, line
            elif line:  # a child's output ended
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
        while name not in self.ended and time.monotonic() < deadline:
            self._next(min(0.2, deadline - time.monotonic()))
        try:
            proc.wait(timeout=max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            raise TimeoutError(f"{name} still running after {timeout_s} s") from None
        while not self.lines_q.empty():
            self._next(0.01)
        return int(proc.returncode)

    def text(self, name: str) -> str:
        return "\n".join(line for n, line in self.all_lines if n == name)
