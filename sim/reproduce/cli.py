"""``sim reproduce``: the paper's tables and figures as Monte Carlo campaigns on Dask."""

from __future__ import annotations

import time
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any, TypeVar

import click

from mavcontract.presets import PRESETS

if TYPE_CHECKING:
    from sim.reproduce.campaign import FlightSpec

__all__ = ["reproduce"]

T = TypeVar("T")
#: where the committed results live: the only results a side-effect refresh of the
#: default report may read (``all`` and ``sweep`` elsewhere leave REPRODUCTION.md alone)
COMMITTED = Path("docs/reproduction")
TARGETS = ("table6", "table8", "table9", "atrest", "sweep", "power", "figures", "report", "all")


@click.command()
@click.argument("target", type=click.Choice(TARGETS, case_sensitive=False))
@click.option(
    "--seeds",
    type=click.IntRange(1, 10_000),
    default=10,
    show_default=True,
    help="Monte Carlo seeds per configuration (0..N-1).",
)
@click.option(
    "--preset",
    "presets",
    type=click.Choice(list(PRESETS), case_sensitive=False),
    multiple=True,
    help="Preset(s) to fly (repeatable). Default: both for table8 and atrest, paper otherwise.",
)
@click.option(
    "--estimator",
    type=click.Choice(["ekf", "truth"]),
    default="ekf",
    show_default=True,
    help="Fly on the EKF's estimate or on the true state.",
)
@click.option(
    "--scheduler",
    default=None,
    metavar="ADDRESS",
    help="Use an existing Dask cluster, e.g. tcp://host:8786 (default: a LocalCluster).",
)
@click.option(
    "--workers",
    type=click.IntRange(0, 256),
    default=None,
    help="LocalCluster worker processes (default: one per core; 0: no Dask, one process).",
)
@click.option(
    "--out",
    type=click.Path(file_okay=False, path_type=Path),
    default=COMMITTED,
    show_default=True,
    help="Directory for the CSVs, JSON summaries, traces and figures.",
)
@click.option(
    "--report",
    "report_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("REPRODUCTION.md"),
    show_default=True,
    help="The report whose generated tables 'report', 'all' and 'sweep' refresh. 'all' and "
    "'sweep' refresh the default one only when --out is the default (the committed results).",
)
@click.option(
    "--law",
    "laws",
    multiple=True,
    metavar="LAW",
    help="Fly these laws in table8 and atrest instead of euler, geometric, switched, in "
    "sweep beside euler and geometric instead of every rule "
    "(repeatable): a variant or your own package.module:Class.",
)
@click.option("--euler-law", default=None, metavar="MODULE:CLASS",
              help="Your law on the Euler side of every switching rule flown.")  # fmt: skip
@click.option("--geometric-law", default=None, metavar="MODULE:CLASS",
              help="Your law on the geometric side of every switching rule flown.")  # fmt: skip
@click.option(
    "--family",
    "families",
    multiple=True,
    type=click.Choice(["T1F", "T4", "BRAKE"]),
    help="sweep: the paths to scale (repeatable; default all three).",
)
@click.option(
    "--level",
    "levels",
    multiple=True,
    type=click.FloatRange(0.48, 2.0),
    help="sweep: peak demanded thrust / maximum thrust (repeatable; default "
    "0.55 0.7 0.85 1.0 1.15).",
)
@click.option("--no-sensitivity", is_flag=True, help="sweep: skip the sensitivity run.")
@click.option("--quiet", is_flag=True, help="No progress bar.")
def reproduce(
    target: str,
    seeds: int,
    presets: tuple[str, ...],
    estimator: str,
    scheduler: str | None,
    workers: int | None,
    out: Path,
    report_path: Path,
    laws: tuple[str, ...],
    euler_law: str | None,
    geometric_law: str | None,
    families: tuple[str, ...],
    levels: tuple[float, ...],
    no_sensitivity: bool,
    quiet: bool,
) -> None:
    """Run the paper's campaigns (Tables 6, 8, 9), draw its figures, refresh REPRODUCTION.md.

    Targets: table6, table8, table9, atrest (Table 8 started at rest), sweep (where
    switching pays), power (endurance and motor adjustment rate), figures, report
    (refresh the report's generated blocks from OUT), all (everything but sweep).

    Each flight is an independent Dask task; the same seeds give the same
    numbers (timing columns aside). Results: OUT/<table>.csv (one row per
    flight), OUT/<table>_summary.json, OUT/figures/*.png.

    \b
    Examples:
      sim reproduce table8 --seeds 10 --preset paper   # 6 paths x 3 laws x 10 seeds
      sim reproduce all                                # every table, figure and the report
      sim reproduce table9 --scheduler tcp://10.0.0.5:8786
      sim reproduce figures --out docs/reproduction    # redraw from existing CSVs
      sim reproduce table8 --law examples.my_law:MyLaw --law switched --out my_results
      sim reproduce sweep --seeds 10                   # where switching pays (CSV, PNG, report)
      sim reproduce sweep --seeds 1 --family BRAKE --level 0.7 --no-sensitivity --out /tmp/b
    """
    from sim.reproduce.campaign import dask_client, git_commit
    from sim.reproduce.tables import CAMPAIGNS, LAW_CAMPAIGNS

    target = target.lower()
    if target == "power" and len(presets) > 1:
        raise click.UsageError("power flies one preset: give --preset once")
    report: Path | None = report_path
    if target in ("all", "sweep"):
        report = _side_report(report_path, out)
    tables = list(CAMPAIGNS) if target == "all" else [target] if target in CAMPAIGNS else []
    law_kw = _law_options([*tables, target], laws, euler_law, geometric_law)
    commit = git_commit()
    if tables:
        where = scheduler or ("one process" if workers == 0 else "a Dask LocalCluster")
        click.echo(f"starting {where}", err=True)
        with dask_client(scheduler, workers) as client:
            for table in tables:
                chosen = presets or (
                    ("paper", "tuned") if table in ("table8", "atrest") else ("paper",)
                )
                kw = law_kw if table in LAW_CAMPAIGNS else {}
                specs = [s for p in chosen for s in CAMPAIGNS[table](seeds, p, estimator, **kw)]
                specs = [_with_sides(s, euler_law, geometric_law) for s in specs]
                _run_table(table, specs, client, out, commit, quiet)
    if target in ("power", "all"):
        _power(seeds, presets, estimator, out, commit)
    if target == "sweep":
        _sweep(seeds, presets, estimator, scheduler, workers, out, report, commit, quiet,
               families, levels, no_sensitivity, laws, euler_law, geometric_law)  # fmt: skip
    if target in ("figures", "all"):
        from sim.reproduce.figures import draw_all

        written, skipped = _need_results(out, draw_all)
        for path in written:
            click.echo(f"figure {path}")
        for name, needs in skipped.items():
            table = needs.split("_")[0].split(".")[0]
            click.echo(f"figure {name} not drawn: it needs {out / needs} "
                       f"(`sim reproduce {table} --out {out}` makes it)", err=True)  # fmt: skip
    if target in ("report", "all") and report is not None:
        from sim.reproduce.report import refresh

        if not report.is_file():
            raise click.ClickException(f"{report}: no such report to refresh")

        changed = _need_results(out, lambda o: refresh(report, o),
                                f"; {report} is left as it was")  # fmt: skip
        click.echo(f"report {report}: {changed} generated block(s) refreshed")


def _sweep(
    seeds: int, presets: tuple[str, ...], estimator: str, scheduler: str | None,
    workers: int | None, out: Path, report_path: Path | None, commit: str, quiet: bool,
    families: tuple[str, ...], levels: tuple[float, ...], no_sensitivity: bool,
    laws: tuple[str, ...] = (), euler_law: str | None = None, geometric_law: str | None = None,
) -> None:  # fmt: skip
    """The aggressiveness sweep and the sensitivity run, their figures and report blocks.
    ``laws`` (``--law``): fly these beside the two fixed laws instead of every rule."""
    from sim.reproduce import sweep
    from sim.reproduce.campaign import dask_client
    from sim.reproduce.report import refresh

    preset = presets[0] if presets else "paper"
    configs = sweep.CONFIGS
    if laws:
        configs = tuple(dict.fromkeys([(p, 0.0) for p in sweep.PURE] + [(x, 0.0) for x in laws]))
    specs = sweep.sweep_specs(seeds, preset, estimator, families or sweep.FAMILIES,
                              levels or sweep.LEVELS, configs)  # fmt: skip
    specs = [_with_sides(s, euler_law, geometric_law) for s in specs]
    with dask_client(scheduler, workers) as client:
        _run_table("sweep", specs, client, out, commit, quiet)
        if not no_sensitivity:
            sens = [_with_sides(s, euler_law, geometric_law)
                    for s in sweep.sensitivity_specs(seeds, preset, estimator)]  # fmt: skip
            _run_table("sensitivity", sens, client, out, commit, quiet)
    for path in sweep.draw_sweep(out):
        click.echo(f"figure {path}")
    if report_path is not None and report_path.is_file():
        names = ("sweep",) if no_sensitivity else ("sweep", "sensitivity")
        changed = refresh(report_path, out, names)
        click.echo(f"report {report_path}: {changed} generated block(s) refreshed")


def _power(seeds: int, presets: tuple[str, ...], estimator: str, out: Path, commit: str) -> None:
    """Endurance and motor adjustment rate: every Table 8 path x law x seed under the
    one ``--preset`` given (else paper), in this process (``seeds`` x 18 short flights)."""
    from sim.reproduce import power

    t0 = time.perf_counter()
    rows = power.measure(seeds, presets[0] if len(presets) == 1 else "paper", estimator)
    path = power.save(out, rows, commit)
    click.echo(f"power: {len(rows)} flights in {time.perf_counter() - t0:.1f} s; written {path}")


def _side_report(report_path: Path, out: Path) -> Path | None:
    """The report ``all`` or ``sweep`` may refresh as a side effect: ``--report`` if
    given, else the default only for results written to the committed directory
    (None: no report). A user's results elsewhere never overwrite the committed one."""
    source = click.get_current_context().get_parameter_source("report_path")
    if source is not click.core.ParameterSource.DEFAULT or out.resolve() == COMMITTED.resolve():
        return report_path
    click.echo(f"{report_path} not refreshed: the results are in {out}, not {COMMITTED} "
               "(--report FILE refreshes a report of your own from them)", err=True)  # fmt: skip
    return None


def _law_options(
    tables: list[str], laws: tuple[str, ...], euler_law: str | None, geometric_law: str | None
) -> dict[str, Any]:
    """Check ``--law``/``--euler-law``/``--geometric-law`` (importing the classes) before
    anything flies; the keyword arguments of the campaigns that take laws."""
    from autopilot.lawcli import law_choice
    from sim.reproduce.tables import LAW_CAMPAIGNS

    if laws and not set(tables) & set(LAW_CAMPAIGNS):
        raise click.UsageError(f"--law chooses the laws of {', '.join(LAW_CAMPAIGNS)} only")
    for law in laws or ("switched",):
        law_choice(law, None, None)
    law_choice("switched", euler_law, geometric_law)
    return {"laws": tuple(laws)} if laws else {}


def _with_sides(spec: FlightSpec, euler_law: str | None, geometric_law: str | None) -> FlightSpec:
    """``spec`` with the user's sides on a switching rule (a fixed or custom law unchanged)."""
    import dataclasses

    if spec.law not in ("switched", "proactive", "attitude") or not (euler_law or geometric_law):
        return spec
    return dataclasses.replace(spec, euler_law=euler_law, geometric_law=geometric_law)


def _run_table(
    table: str, specs: list[FlightSpec], client: Any, out: Path, commit: str, quiet: bool
) -> None:
    import pandas as pd

    from sim.reproduce.campaign import run_campaign
    from sim.reproduce.store import save_table
    from sim.reproduce.tables import summarise

    t0 = time.perf_counter()
    rows = run_campaign(specs, client, None if quiet else _progress(len(specs)))
    wall = time.perf_counter() - t0
    for row in rows:
        row["git_commit"] = commit
    frame = pd.DataFrame([{k: v for k, v in r.items() if k != "trace"} for r in rows])
    save_table(out, table, rows, summarise(table, frame))
    failed = int((frame["exit_status"] != "complete").sum())
    click.echo(
        f"{table}: {len(rows)} flights in {wall:.1f} s ({len(rows) / wall:.1f} flights/s), "
        f"{failed} did not complete; written {out / (table + '.csv')}"
    )


def _need_results(out: Path, action: Callable[[Path], T], unreadable: str = "") -> T:
    """``action(out)``; a missing or unreadable result file is one line, exit 1
    (``unreadable``: what to add then)."""
    from sim.reproduce.store import ResultsError

    try:
        return action(out)
    except FileNotFoundError as exc:
        raise click.ClickException(
            f"{exc.filename or exc}: not found; run `sim reproduce all --out {out}` first"
        ) from None
    except ResultsError as exc:
        raise click.ClickException(f"{exc}{unreadable}") from None


def _progress(total: int) -> Callable[[int, int], None]:
    from tqdm import tqdm

    bar = tqdm(total=total, unit="flight", leave=False, disable=None)

    def on_done(done: int, _total: int) -> None:
        bar.update(done - bar.n)
        if done >= total:
            bar.close()

    return on_done
