"""The law options' values made real: parsed, imported and built once, before anything
flies (the options themselves are ``mavcontract.process.law_options``)."""

from __future__ import annotations

from typing import TYPE_CHECKING

import click

if TYPE_CHECKING:  # the loader imports the supervisor (numba): only when a command runs
    from autopilot.control.custom import LawChoice
    from mavcontract.presets import Preset

__all__ = ["law_choice"]


def law_choice(
    law: str, euler_law: str | None, geometric_law: str | None, preset: Preset | None = None
) -> LawChoice:
    """The parsed options, every custom class imported (and built once on ``preset``);
    a mistake is a ``click.BadParameter`` (one line, exit 2)."""
    from autopilot.control.custom import LawChoice, LawSpecError, load_law_class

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
