"""The law options every command line that flies shares: ``--law``, ``--euler-law``,
``--geometric-law`` (see :mod:`autopilot.control.custom` for the contract)."""

from __future__ import annotations

from collections.abc import Callable
from typing import TypeVar

import click

from autopilot.control.custom import VARIANTS, LawChoice, LawSpecError, load_law_class
from autopilot.params import Preset

__all__ = ["LAW_HELP", "law_choice", "law_options"]

F = TypeVar("F", bound=Callable[..., object])

LAW_HELP = (
    "euler | geometric (fixed laws), switched (dual threshold), proactive | attitude "
    "(single threshold, Sec. 4.3), or a law of your own flown alone: package.module:Class "
    "or an installed dualswitch.laws entry point."
)
SIDE_HELP = "Fly the {side} side of the switched pair with this law (package.module:Class)."


def law_options(default: str = "switched") -> Callable[[F], F]:
    """Add ``--law``, ``--euler-law`` and ``--geometric-law`` to a click command."""

    def decorate(f: F) -> F:
        for side in ("geometric", "euler"):
            f = click.option(
                f"--{side}-law", f"{side}_law", default=None, metavar="MODULE:CLASS",
                help=SIDE_HELP.format(side=side),
            )(f)  # fmt: skip
        metavar = "|".join(VARIANTS) + "|MODULE:CLASS"
        return click.option(
            "--law", default=default, show_default=True, metavar=metavar, help=LAW_HELP
        )(f)

    return decorate


def law_choice(
    law: str, euler_law: str | None, geometric_law: str | None, preset: Preset | None = None
) -> LawChoice:
    """The parsed options, every custom class imported (and built once on ``preset``);
    a mistake is a ``click.BadParameter`` (one line, exit 2)."""
    try:
        choice = LawChoice.parse(law, euler_law, geometric_law)
    except LawSpecError as exc:
        raise click.BadParameter(str(exc), param_hint="--law") from None
    hints = {"euler": "--law" if choice.label == choice.euler else "--euler-law",
             "geometric": "--geometric-law"}  # fmt: skip
    for side, spec in choice.custom.items():
        try:
            cls = load_law_class(spec)
            if preset is not None:
                cls(preset)
        except LawSpecError as exc:
            raise click.BadParameter(str(exc), param_hint=hints[side.value]) from None
        except Exception as exc:  # noqa: BLE001 - the user's constructor
            raise click.BadParameter(
                f"{spec}({preset.name if preset else ''}) failed: {type(exc).__name__}: {exc}",
                param_hint=hints[side.value],
            ) from None
    return choice
