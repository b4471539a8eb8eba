"""Process plumbing shared by the MAVLink processes (vehicle, autopilot, launcher)."""

from __future__ import annotations

import gc
import hashlib
import importlib
import math
import os
import re
import signal
import sys
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import click

from mavcontract.instances import MAX_INSTANCE

__all__ = ["CPU", "INSTANCE", "SEED", "SPEED", "HomeType", "LazyChoice", "SignalStop",
           "exit_now", "install_signal_stop", "kernels_cold", "law_options", "lazy",
           "pin_to_cpu", "run_cli", "say_if_compiling", "wakers"]  # fmt: skip

#: an exception class as ``"module:Name"``: matched only if that module was imported
#: (it cannot have raised otherwise), so naming it imports nothing
Errors = tuple[type[Exception] | str, ...]

#: ``--instance N``: PX4's SITL instance numbering (:mod:`mavcontract.instances`)
INSTANCE = click.IntRange(0, MAX_INSTANCE)
COMPILING = "compiling the flight kernels (first run only, about 30 s)"


def _classes(errors: Errors) -> tuple[type[Exception], ...]:
    out: list[type[Exception]] = []
    for e in errors:
        if isinstance(e, str):
            module, _, name = e.partition(":")
            if module in sys.modules:
                out.append(getattr(sys.modules[module], name))
        else:
            out.append(e)
    return tuple(out)


def run_cli(
    cli: click.Group,
    prog: str,
    argv: list[str] | None,
    usage_errors: Errors = (),
    runtime_errors: Errors = (),
) -> int:
    """Run a click CLI the way every command of ours ends: one line on stderr, never
    a traceback; exit code 2 for a usage error (or ``usage_errors``: a bad file),
    1 for a runtime failure (``runtime_errors``, OSError), 130 on Ctrl-C."""
    usage, runtime = (lambda: _classes(usage_errors)), (lambda: _classes(runtime_errors))
    try:
        cli.main(args=argv, prog_name=prog, standalone_mode=False)
    except click.UsageError as exc:
        click.echo(f"{prog}: error: {exc.format_message()}", err=True)
        return 2
    except usage() as exc:
        click.echo(f"{prog}: error: {exc}", err=True)
        return 2
    except click.ClickException as exc:  # a runtime failure a command explained
        click.echo(f"{prog}: error: {exc.format_message()}", err=True)
        return exc.exit_code
    except (click.Abort, KeyboardInterrupt):
        click.echo(f"{prog}: aborted", err=True)
        return 130
    except (OSError, *runtime()) as exc:  # type: ignore[misc]
        click.echo(f"{prog}: error: {exc}", err=True)
        return 1
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


class SignalStop:
    """SIGINT/SIGTERM set a flag the main loop checks (calling this object), so it ends
    cleanly (logs saved); and a byte arrives on :meth:`fileno` at once
    (``signal.set_wakeup_fd``), so a loop waiting in ``select`` on it wakes up
    instead of sleeping out its timeout."""

    def __init__(self) -> None:
        self.stopped = False
        self._read, write = os.pipe()
        os.set_blocking(self._read, False)
        os.set_blocking(write, False)
        signal.set_wakeup_fd(write)
        signal.signal(signal.SIGINT, self._handler)
        signal.signal(signal.SIGTERM, self._handler)

    def _handler(self, signum: int, frame: object) -> None:
        self.stopped = True

    def __call__(self) -> bool:
        return self.stopped

    def fileno(self) -> int:
        """Readable once a signal came (for ``select``)."""
        return self._read


#: ``--cpu N`` of the two SITL processes (the launcher gives both the same one)
CPU = click.option(
    "--cpu", type=click.IntRange(min=0), default=None,
    help="Run on this CPU once started (the SITL launcher puts the vehicle and the "
    "autopilot on one: lockstep alternates them, and waking a process on another CPU "
    "costs more than a step) [default: wherever the OS puts it].",
)  # fmt: skip


def pin_to_cpu(cpu: int | None) -> str | None:
    """Run this process on CPU ``cpu`` from now on (None: leave it to the OS). Returns
    a note if that cannot be done (no such CPU, or an OS without affinity)."""
    if cpu is None:
        return None
    if not hasattr(os, "sched_setaffinity"):
        return f"--cpu {cpu} ignored: this OS does not set CPU affinity"
    try:
        os.sched_setaffinity(0, {cpu})
    except OSError as exc:
        return f"--cpu {cpu} ignored: {exc.strerror}"
    return None


def start_up_begins() -> None:
    """A serve command starts: no cyclic garbage collection until :func:`start_up_ends`.
    Its imports (numpy, scipy, numba) and kernel loads create hundreds of thousands of
    objects that live for the whole process, and the collector would walk them again
    and again: 0.13-0.15 s of the autopilot's 1.05 s of start-up CPU here."""
    gc.disable()


def start_up_ends() -> None:
    """The start-up is over: what it made is frozen (never walked by a collection
    again) and the collector runs as usual for what the flight makes."""
    gc.freeze()
    gc.enable()


def exit_now(code: int) -> None:
    """End a long-running process (``sim serve``, ``autopilot serve``) once its work is
    saved: output flushed, then ``os._exit``. The interpreter's own teardown of numba,
    llvmlite and scipy costs 0.4-2 s of CPU here and saves nothing of ours (logs and
    state files are written and closed before), and every ``gcs`` command that stops
    a SITL waits for it."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)


def install_signal_stop() -> SignalStop:
    """SIGINT/SIGTERM end the main loop cleanly; see :class:`SignalStop`."""
    return SignalStop()


def wakers(stop: Callable[[], bool]) -> list[Any]:
    """What a runner adds to its ``select``: the stop's descriptor, if it has one."""
    return [stop] if isinstance(stop, SignalStop) else []


class _Speed(click.ParamType):
    """N times real time (N > 0), or ``max``."""

    name = "N|max"

    def convert(
        self, value: object, param: click.Parameter | None, ctx: click.Context | None
    ) -> float:
        if isinstance(value, float):
            return value
        text = str(value).strip().lower()
        if text == "max":
            return math.inf
        try:
            speed = float(text)
        except ValueError:
            self.fail(f"{value!r} is not a number or 'max'", param, ctx)
        if not speed > 0 or not math.isfinite(speed):
            self.fail(f"speed must be > 0 (or 'max'), got {value!r}", param, ctx)
        return speed


class HomeType(click.ParamType):
    """``LAT,LON,ALT`` in degrees and metres AMSL."""

    name = "LAT,LON,ALT"

    def convert(
        self, value: object, param: click.Parameter | None, ctx: click.Context | None
    ) -> tuple[float, float, float]:
        if isinstance(value, tuple):
            return value
        try:
            lat, lon, alt = (float(x) for x in str(value).split(","))
        except ValueError:
            self.fail(f"{value!r} is not LAT,LON,ALT (three numbers)", param, ctx)
        if not (-90 <= lat <= 90 and -180 <= lon <= 180 and -500 <= alt <= 9000):
            self.fail(
                f"{value!r} is out of range (lat +-90, lon +-180, alt -500..9000 m)", param, ctx
            )
        return lat, lon, alt


SPEED = _Speed()
#: a random seed: numpy takes any whole number >= 0 (a negative one is a usage error)
SEED = click.IntRange(min=0)


def _law_form(ctx: click.Context, param: click.Parameter, value: str | None) -> str | None:
    """A law name checked for its form only (``mavcontract.lawspec``): nothing is
    imported here; the process that flies it imports it and says if that fails."""
    from mavcontract import lawspec

    if value is None:
        return None
    why = lawspec.form_error(value, variant_allowed=param.name == "law")
    if why:
        raise click.BadParameter(why)
    return value.lower() if value.lower() in lawspec.VARIANTS else value


def law_options(default: str = "switched") -> Callable[[Any], Any]:
    """``--law``, ``--euler-law`` and ``--geometric-law`` for every command that flies
    (or starts something that flies): a variant or a law of one's own."""
    from mavcontract import lawspec

    def decorate(f: Any) -> Any:
        for side in ("geometric", "euler"):
            f = click.option(
                f"--{side}-law",
                default=None,
                callback=_law_form,
                metavar="MODULE:CLASS",
                help=f"Fly the {side} side of the switched pair with this law.",
            )(f)
        return click.option(
            "--law",
            default=default,
            show_default=True,
            callback=_law_form,
            metavar="|".join(lawspec.VARIANTS) + "|MODULE:CLASS",
            help="euler | geometric (fixed laws), switched (dual threshold), proactive | "
            "attitude (single threshold, Sec. 4.3), or a law of your own flown alone: "
            f"package.module:Class or an installed {lawspec.ENTRY_POINT_GROUP} entry point.",
        )(f)

    return decorate


_CACHED_KERNEL = re.compile(r"^\s*@njit\(cache=True", re.MULTILINE)


def kernels_cold(*packages: Path) -> bool:
    """True if a numba kernel (``@njit(cache=True)``) in these package directories (or
    these modules, a path ending ``.py``) has no cache index for its source as it is, so
    its first call compiles it.

    Read from the files only (numba's ``__pycache__/<module>.<kernel>-<line>.py*.nbi``,
    or under ``NUMBA_CACHE_DIR``): no numba import. numba stamps an index with the
    SHA-256 of the module's source (so a checkout that rewrites a file unchanged keeps
    its caches): an index holding that digest is warm. An index newer than the source
    counts as warm too (older numba versions stamped the modification time instead).
    """
    cache_dir = os.environ.get("NUMBA_CACHE_DIR")
    for pkg in packages:
        for src in [pkg] if pkg.suffix == ".py" else pkg.rglob("*.py"):
            source = src.read_bytes()
            text = source.decode("utf-8", errors="replace")
            if not _CACHED_KERNEL.search(text):  # a decorator line, not a mention in a docstring
                continue
            pattern = f"{src.stem}.*.nbi"
            index = (Path(cache_dir).rglob(pattern) if cache_dir
                     else (src.parent / "__pycache__").glob(pattern))  # fmt: skip
            stamp, files = src.stat().st_mtime, list(index)
            if any(f.stat().st_mtime >= stamp for f in files):
                continue
            digest = hashlib.sha256(source).digest()  # (only where the times do not tell)
            if not any(digest in f.read_bytes() for f in files):
                return True
    return False


def say_if_compiling(say: Callable[[str], None], *packages: Path) -> None:
    """Say :data:`COMPILING` (one line) before a command compiles kernels on a cold cache."""
    if kernels_cold(*packages):
        say(COMPILING)


class LazyChoice(click.Choice):
    """A ``click.Choice`` whose choices are computed when first needed (a command's
    own help or parsing), so declaring it imports nothing heavy."""

    def __init__(self, load: Callable[[], Sequence[str]], case_sensitive: bool = True) -> None:
        self._load = load
        self._loaded: Sequence[str] | None = None
        super().__init__([], case_sensitive)

    @property  # type: ignore[override]
    def choices(self) -> Sequence[str]:
        if self._loaded is None:
            self._loaded = tuple(self._load())
        return self._loaded

    @choices.setter
    def choices(self, value: Sequence[str]) -> None:  # click.Choice.__init__ sets it
        pass


def lazy(module: str, name: str) -> Callable[..., Any]:
    """A stand-in for the callable ``module.name`` that imports the module at its first call."""

    def call(*args: Any, **kwargs: Any) -> Any:
        return getattr(importlib.import_module(module), name)(*args, **kwargs)

    call.__name__ = name
    return call
