"""Process plumbing shared by the MAVLink processes (vehicle, autopilot, launcher)."""

from __future__ import annotations

import math
import signal
from collections.abc import Callable
from typing import Any

import click

__all__ = ["SEED", "SPEED", "HomeType", "install_signal_stop", "law_options", "run_cli"]


def run_cli(
    cli: click.Group,
    prog: str,
    argv: list[str] | None,
    usage_errors: tuple[type[Exception], ...] = (),
    runtime_errors: tuple[type[Exception], ...] = (),
) -> int:
    """Run a click CLI the way every command of ours ends: one line on stderr, never
    a traceback; exit code 2 for a usage error (or ``usage_errors``: a bad file),
    1 for a runtime failure (``runtime_errors``, OSError), 130 on Ctrl-C."""
    try:
        cli.main(args=argv, prog_name=prog, standalone_mode=False)
    except click.UsageError as exc:
        click.echo(f"{prog}: error: {exc.format_message()}", err=True)
        return 2
    except usage_errors as exc:
        click.echo(f"{prog}: error: {exc}", err=True)
        return 2
    except click.ClickException as exc:  # a runtime failure a command explained
        click.echo(f"{prog}: error: {exc.format_message()}", err=True)
        return exc.exit_code
    except (click.Abort, KeyboardInterrupt):
        click.echo(f"{prog}: aborted", err=True)
        return 130
    except (OSError, *runtime_errors) as exc:  # type: ignore[misc]
        click.echo(f"{prog}: error: {exc}", err=True)
        return 1
    except SystemExit as exc:
        return int(exc.code or 0)
    return 0


def install_signal_stop() -> Callable[[], bool]:
    """SIGINT/SIGTERM set a flag the main loop checks, so it ends cleanly (logs saved)."""
    flag = {"stop": False}

    def handler(signum: int, frame: object) -> None:
        flag["stop"] = True

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)
    return lambda: flag["stop"]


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
