"""``autopilot``: the flight controller's command line.

Today: ``autopilot presets`` prints every parameter of a preset with unit,
range and source. The MAVLink process (``autopilot serve``) comes with the
SITL work.
"""

from __future__ import annotations

import dataclasses
import sys

import click

from autopilot import __version__
from autopilot.params import PRESETS, get_preset, spec_of


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="autopilot")
def cli() -> None:
    """The virtual flight controller (dual-threshold switched Euler PD / SE(3) law)."""


@cli.command()
@click.option(
    "--preset",
    type=click.Choice(list(PRESETS), case_sensitive=False),
    default="paper",
    show_default=True,
)
def presets(preset: str) -> None:
    """Print every parameter of PRESET: value, unit, range, source.

    \b
    Example:
      autopilot presets --preset tuned
    """
    p = get_preset(preset.lower())
    click.echo(f"preset {p.name}")
    for group in (p.vehicle, p.euler, p.geometric, p.supervisor, p.sim, p.offsets):
        click.echo(f"[{type(group).__name__}]")
        for f in dataclasses.fields(group):
            meta = spec_of(group, f.name)
            click.echo(
                f"  {f.name:<20} {getattr(group, f.name)!s:>10} {meta['unit']:<14} "
                f"[{meta['min']}, {meta['max']}]  {meta['source']}"
            )


def main(argv: list[str] | None = None) -> int:
    """Entry point: usage errors give one line and exit code 2."""
    try:
        cli.main(args=argv, prog_name="autopilot", standalone_mode=False)
    except click.UsageError as exc:
        click.echo(f"autopilot: error: {exc.format_message()}", err=True)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
