"""A ``gcs`` command run as a user runs it, with its output read as it comes and its
SITL children found by pid (to kill or pause them as a crash or a busy machine would)."""

from __future__ import annotations

import contextlib
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

GCS = [sys.executable, "-m", "gcs.cli"]


class Command:
    """One process with stdout and stderr merged, read by a thread into ``lines``."""

    def __init__(self, args: list[str]) -> None:
        self.proc = subprocess.Popen(args, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, bufsize=1)  # fmt: skip
        self.lines: list[str] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(line.rstrip("\n"))

    @property
    def output(self) -> str:
        return "\n".join(self.lines)

    def wait_line(self, text: str, timeout_s: float) -> bool:
        """True once a line contains ``text``; False if the process ended or time ran out."""
        end = time.monotonic() + timeout_s
        while time.monotonic() < end:
            if any(text in line for line in self.lines):
                return True
            if self.proc.poll() is not None and not self._reader.is_alive():
                return False
            time.sleep(0.05)
        return False

    def wait(self, timeout_s: float) -> int:
        code = self.proc.wait(timeout=timeout_s)
        self._reader.join(timeout=5.0)
        return code

    def child(self, module: str) -> int:
        """Pid of the child process running ``python -m <module>``."""
        for stat in Path("/proc").glob("[0-9]*/stat"):
            with contextlib.suppress(OSError, IndexError, ValueError):
                ppid = int(stat.read_text().rsplit(")", 1)[1].split()[1])
                if ppid != self.proc.pid:
                    continue
                cmdline = (stat.parent / "cmdline").read_bytes().split(b"\0")
                if module.encode() in cmdline:
                    return int(stat.parent.name)
        raise LookupError(f"no child {module} of {self.proc.pid}:\n{self.output[-2000:]}")

    def stop(self) -> None:
        """Stop it (and so its children) if a test left it running."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGINT)
            try:
                self.proc.wait(timeout=20)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout=10)


def gone(pid: int, timeout_s: float = 10.0) -> bool:
    """True once ``pid`` no longer runs (exited: gone or a zombie); looks at least once."""
    end = time.monotonic() + timeout_s
    while True:
        try:
            state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            return True
        if state in ("Z", "X"):
            return True
        if time.monotonic() >= end:
            return False
        time.sleep(0.05)


def pause(pid: int, seconds: float) -> None:
    """SIGSTOP ``pid`` for ``seconds`` (a process the machine did not run that long)."""
    os.kill(pid, signal.SIGSTOP)
    try:
        time.sleep(seconds)
    finally:
        os.kill(pid, signal.SIGCONT)
