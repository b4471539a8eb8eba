"""The SITL options, declared once, for every ``gcs`` command that starts a SITL.

``@sitl_options(speed=...)`` gives a command ``--law`` (and ``--euler-law``,
``--geometric-law``), ``--preset``, ``--noise``, ``--scenario``, ``--seed``,
``--speed``, ``--home``, ``--instance``, ``--sim-port`` and ``--cpu``, and passes them to
the command as one :class:`SitlOptions` (keyword ``sitl``). Choices ignore
case (``--preset TUNED`` is ``tuned``), as in ``sim`` and ``autopilot``.
Used by ``gcs sitl`` and ``gcs fly``; only the ``--speed`` default differs
(real time for a SITL one watches, ``max`` for a scripted flight).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import click

from mavcontract.lawspec import VARIANTS, law_label
from mavcontract.process import INSTANCE, SEED, SPEED, HomeType, LazyChoice, law_options

__all__ = ["NOISE", "PRESET", "SCENARIO", "SitlOptions", "refuse_with", "sitl_options"]


def _trajectories() -> list[str]:
    from mavcontract.trajectory import TRAJECTORIES

    return list(TRAJECTORIES)


def _presets() -> list[str]:
    from mavcontract.presets import PRESETS

    return list(PRESETS)


def _noise_presets() -> list[str]:
    from mavcontract.presets import NOISE_PRESETS

    return list(NOISE_PRESETS)


PRESET = LazyChoice(_presets, case_sensitive=False)
NOISE = LazyChoice(_noise_presets, case_sensitive=False)
SCENARIO = LazyChoice(lambda: ["calm", *_trajectories()], case_sensitive=False)

_NAMES = ("law", "euler_law", "geometric_law", "preset", "noise", "scenario", "seed", "speed",
          "home", "instance", "sim_port", "cpu")  # fmt: skip


class CpuChoice(click.ParamType):
    """``auto``, ``any`` or the number of a CPU this process may use (:mod:`gcs.cpus`)."""

    name = "auto|any|N"

    def convert(self, value: Any, param: click.Parameter | None, ctx: click.Context | None) -> str:
        from gcs.cpus import allowed_cpus

        text = str(value).strip().lower()
        if text in ("auto", "any"):
            return text
        cpus = allowed_cpus()
        if not text.isdigit() or (cpus and int(text) not in cpus):
            self.fail(f"{value!r} is not auto, any or one of the CPUs {cpus}", param, ctx)
        return str(int(text))


@dataclass(frozen=True)
class SitlOptions:
    """What the SITL options said (``None``: not given)."""

    law: str
    euler_law: str | None
    geometric_law: str | None
    preset: str
    noise: str
    scenario: str | None  # None: the trajectory's own (T3 -> its gust), else calm
    seed: int
    speed: float  # times real time; inf: as fast as it goes
    home: tuple[float, float, float] | None  # LAT, LON, ALT (deg, deg, m AMSL)
    instance: int | None
    sim_port: int | None
    cpu: str = "auto"

    @property
    def pace(self) -> str:
        """``--speed`` as the child processes take it."""
        return "max" if math.isinf(self.speed) else repr(self.speed)

    @property
    def law_label(self) -> str:
        """The laws flown, as results name them (``switched[geometric=a:A]``...)."""
        law = self.law.lower() if self.law.lower() in VARIANTS else self.law
        return law_label(law, self.euler_law, self.geometric_law)

    @property
    def side_laws(self) -> list[str]:
        """The autopilot options that replace a side of the switched pair."""
        out = []
        sides = (("--euler-law", self.euler_law), ("--geometric-law", self.geometric_law))
        for flag, spec in sides:
            if spec:
                out += [flag, spec]
        return out

    def config(self, home: tuple[float, float, float] | None = None) -> dict[str, Any]:
        """:class:`gcs.sitl.SitlConfig` keywords (scenario, ports and instance aside);
        ``home`` (LAT, LON, ALT) overrides ``--home``."""
        where = home or self.home
        return {
            "law": self.law, "preset": self.preset, "noise": self.noise, "seed": self.seed,
            "speed": self.pace, "home": ",".join(map(repr, where)) if where else None,
            "autopilot_args": self.side_laws, "cpu": self.cpu,
        }  # fmt: skip


def sitl_options(speed: str = "1") -> Callable[[Any], Any]:
    """The SITL options on a click command; it gets them as ``sitl=SitlOptions(...)``."""

    def decorate(f: Any) -> Any:
        @functools.wraps(f)
        def run(*args: Any, **kwargs: Any) -> Any:
            opts = SitlOptions(**{name: kwargs.pop(name) for name in _NAMES})
            return f(*args, sitl=opts, **kwargs)

        options = [
            click.option("--preset", type=PRESET, default="paper", show_default=True,
                         help="SITL parameter preset (any case)."),
            click.option("--noise", type=NOISE, default="mems", show_default=True,
                         help="SITL sensor noise preset (any case)."),
            click.option("--scenario", type=SCENARIO, default=None,
                         help="SITL disturbances (default: the trajectory's own, e.g. T3's "
                         "gust; calm for a mission file or on the ground)."),
            click.option("--seed", type=SEED, default=0, show_default=True,
                         help="SITL sensor-noise seed."),
            click.option("--speed", type=SPEED, default=speed, show_default=True,
                         help="SITL speed: N times real time, or 'max'."),
            click.option("--home", type=HomeType(), default=None,
                         help="SITL home LAT,LON,ALT (deg, deg, m AMSL) [default: the "
                         "mission file's planned home, else PX4's]."),
            click.option("--instance", type=INSTANCE, default=None,
                         help="SITL instance N (PX4's numbering): system id N+1, vehicle on "
                         "UDP 4560+N, ground links to 14550 and 14540+N [gcs sitl: 0; gcs fly: "
                         "free ports, system id 1]."),
            click.option("--cpu", type=CpuChoice(), default="auto", show_default=True,
                         help="CPU the SITL's vehicle and autopilot share once started "
                         "(lockstep alternates them; a wake-up on another CPU costs more "
                         "than a step): auto = the least busy now, any = the OS's choice, "
                         "or a CPU number."),
            click.option("--sim-port", type=click.IntRange(0, 65535), default=None,
                         help="UDP port of the SITL's vehicle [default: 4560+N; gcs fly "
                         "without --instance: a free one; 0 = a free one]."),
        ]  # fmt: skip
        decorated: Any = law_options()(run)
        for option in reversed(options):
            decorated = option(decorated)
        return decorated

    return decorate


def refuse_with(other: str, allowed: tuple[str, ...] = ()) -> None:
    """A usage error if a SITL option (but ``allowed``) was given on the command line
    together with ``other`` (e.g. ``--connect``: an existing vehicle, no SITL started)."""
    from click.core import ParameterSource

    ctx = click.get_current_context()
    for name in _NAMES:
        if name not in allowed and ctx.get_parameter_source(name) is ParameterSource.COMMANDLINE:
            flag = "--" + name.replace("_", "-")
            raise click.UsageError(f"{flag} is a SITL option: not with {other} (no SITL started)")
