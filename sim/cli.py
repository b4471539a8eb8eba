"""``sim``: the simulator's command line.

``sim run T2 --law switched --preset paper`` flies one trajectory in process
(no sockets) and prints its metrics; ``sim run --all`` prints the paper's
Table 8 layout (T1-T4 by the three laws) for one preset.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

import click
import numpy as np

from mavcontract.instances import sim_port
from mavcontract.presets import NOISE_PRESETS, PRESETS, BatteryParams, Home, get_preset
from mavcontract.process import (
    CPU,
    INSTANCE,
    SEED,
    SPEED,
    HomeType,
    exit_now,
    install_signal_stop,
    law_options,
    run_cli,
    say_if_compiling,
    start_up_begins,
)
from mavcontract.streams import Variant
from mavcontract.trajectory import TRAJECTORIES
from mavcontract.udp import PortInUse, parse_url

if TYPE_CHECKING:
    from sim.run import FlightResult

LAW_CHOICES = [v.value for v in Variant]
SCENARIOS = ["calm", *TRAJECTORIES]
TABLE8_TRAJECTORIES = ("T1", "T2", "T3", "T4")
TABLE8_LAWS = (Variant.EULER, Variant.GEOMETRIC, Variant.DUAL)
MAX_EVENTS = 20


def _format_summary(r: FlightResult) -> str:
    on = "truth" if r.estimator == "truth" else f"ekf ({r.noise} sensors)"
    lines = [
        f"{r.trajectory} | law {r.law} | preset {r.preset} | seed {r.seed} | on {on} | "
        f"{r.exit_status.value}",
        f"  duration      {r.duration_s:8.2f} s",
        f"  RMSE          {r.rmse_m:8.3f} m",
        f"  energy        {r.energy_kj:8.3f} kJ   (hover floor {r.hover_floor_kj:.3f} kJ)",
        f"  max thrust    {r.max_thrust_n:8.1f} N    (limit 80 N)",
        f"  CPU           {r.cpu_ms:8.1f} ms   ({r.cpu_us_per_step:.1f} us/step, laws+supervisor)",
        f"  real time     {r.realtime_factor:8.0f} x    (flight loop, {r.wall_s:.3f} s wall)",
        f"  switches      {r.switches:8d}",
    ]
    if r.law_fault is not None:
        f = r.law_fault
        lines.append(
            f"  LAW FAULT     t={f.t:.2f} s: {f.reason}; the built-in Euler law flew on from there"
        )
    if r.estimator == "ekf":
        rej = ", ".join(f"{k} {v}" for k, v in r.rejected.items())
        lines += [
            f"  estimate err  {r.est_pos_rmse_m:8.3f} m, {r.est_vel_rmse_m_s:.3f} m/s, "
            f"{r.est_att_rmse_deg:.2f} deg RMSE (EKF vs truth)",
            f"  EKF CPU       {r.est_cpu_ms:8.1f} ms   rejected: {rej}",
        ]
    if r.events:
        lines.append("  events:")
        shown = r.events if len(r.events) <= MAX_EVENTS else r.events[:MAX_EVENTS]
        for e in shown:
            lines.append(
                f"    t={e.t:6.2f} s  {e.kind:<11} P={e.p:<9.3g} Psi={e.psi:<6.3f} "
                f"tier={e.tier.name.lower():<6} law={e.law.value:<9} ({e.reason})"
            )
        if len(r.events) > MAX_EVENTS:
            lines.append(f"    ... {len(r.events) - MAX_EVENTS} more (--json lists all)")
    return "\n".join(lines)


def _table8(preset_name: str, seed: int, estimator: str, noise: str) -> str:
    from sim.run import fly

    preset = get_preset(preset_name)
    rows = {
        tr: {v: fly(tr, v, preset, seed, estimator=estimator, noise=noise) for v in TABLE8_LAWS}
        for tr in TABLE8_TRAJECTORIES
    }
    head = f"{'':16}" + "".join(f"{v.value:>12}" for v in TABLE8_LAWS)
    on = "true state" if estimator == "truth" else f"EKF estimate ({noise} sensors)"
    out = [f"Table 8 layout, preset {preset_name}, seed {seed}, flown on {on}", head]
    metrics = (
        ("RMSE (m)", lambda r: f"{r.rmse_m:12.3f}"),
        ("Energy (kJ)", lambda r: f"{r.energy_kj:12.2f}"),
        ("CPU (ms)", lambda r: f"{r.cpu_ms:12.1f}"),
        ("Switches", lambda r: f"{r.switches:12d}"),
    )
    for label, fmt in metrics:
        out.append(label)
        for tr, by_law in rows.items():
            floor = (
                f"   floor {by_law[Variant.EULER].hover_floor_kj:.2f}" if "Energy" in label else ""
            )
            out.append(f"  {tr:14}" + "".join(fmt(by_law[v]) for v in TABLE8_LAWS) + floor)
    return "\n".join(out)


ROOT = Path(__file__).resolve().parent.parent


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(package_name="dualswitch-autopilot", prog_name="sim")
@click.pass_context
def cli(ctx: click.Context) -> None:
    """The simulated vehicle: in-process flights (run), the SITL vehicle (serve), campaigns."""
    if ctx.invoked_subcommand == "reproduce" and not {"-h", "--help"} & set(ctx.args):
        _say_if_compiling()


def _say_if_compiling() -> None:
    """One line on stderr if the flight kernels' caches are cold (``run`` says it once its
    command line is good, so a mistake is one line still)."""
    say_if_compiling(lambda text: click.echo(f"sim: {text}", err=True),
                     ROOT / "sim", ROOT / "autopilot")  # fmt: skip


@cli.command()
@click.argument(
    "trajectory", required=False, type=click.Choice(list(TRAJECTORIES), case_sensitive=False)
)
@law_options(Variant.DUAL.value)
@click.option(
    "--preset",
    type=click.Choice(list(PRESETS), case_sensitive=False),
    default="paper",
    show_default=True,
    help="paper: the paper's values read literally; tuned: our gains.",
)
@click.option(
    "--estimator",
    type=click.Choice(["ekf", "truth"], case_sensitive=False),
    default="ekf",
    show_default=True,
    help="What the laws fly on: the EKF's estimate from simulated sensors, or true state.",
)
@click.option(
    "--noise",
    type=click.Choice(list(NOISE_PRESETS), case_sensitive=False),
    default="mems",
    show_default=True,
    help="Sensor noise (with --estimator ekf): realistic MEMS, or the paper's Sec. 3.1 figures.",
)
@click.option(
    "--seed",
    type=SEED,
    default=0,
    show_default=True,
    help="Seed of start offsets and sensor noise.",
)
@click.option("--json", "as_json", is_flag=True, help="Print one JSON object instead.")
@click.option(
    "--plot",
    type=click.Path(dir_okay=False, writable=True, path_type=Path),
    help="Write a PNG: track vs reference, P and Psi, active law.",
)
@click.option(
    "--plot-estimate",
    type=click.Path(dir_okay=False, writable=True, path_type=Path),
    help="With --estimator ekf: write a PNG of the estimate against truth.",
)
@click.option(
    "--wire",
    is_flag=True,
    help="Pass every sensor sample and actuator reply through the SITL's MAVLink messages "
    "(packed and decoded in process): what a lockstep SITL flight gives, bit for bit.",
)
@click.option("--all", "all_", is_flag=True, help="Table 8 layout: T1-T4 by the three laws.")
def run(
    trajectory: str | None,
    law: str,
    euler_law: str | None,
    geometric_law: str | None,
    preset: str,
    estimator: str,
    noise: str,
    seed: int,
    as_json: bool,
    plot: Path | None,
    plot_estimate: Path | None,
    wire: bool,
    all_: bool,
) -> None:
    """Fly TRAJECTORY in process (no sockets) and print its metrics.

    \b
    Examples:
      sim run T2 --law switched --preset paper
      sim run T4 --law geometric --json
      sim run T2 --law examples.my_law:MyLaw          # a law of your own
      sim run T2 --geometric-law examples.my_law:MyLaw  # ... as one side of the pair
      sim run T1F --plot t1f.png
      sim run T2 --plot-estimate ekf.png --noise paper
      sim run --all --preset tuned
    """
    from autopilot.lawcli import law_choice

    if all_ and trajectory is not None:
        raise click.UsageError(f"give a TRAJECTORY ({trajectory}) or --all, not both")
    if plot_estimate is not None and estimator.lower() != "ekf":
        raise click.UsageError("--plot-estimate needs --estimator ekf")
    if wire and estimator.lower() != "ekf":
        raise click.UsageError("--wire needs --estimator ekf (the SITL flies on the EKF)")
    if trajectory is None and not all_:
        raise click.UsageError(
            "give a TRAJECTORY (one of " + ", ".join(TRAJECTORIES) + ") or --all"
        )
    chosen = law_choice(law, euler_law, geometric_law, get_preset(preset.lower()))
    _say_if_compiling()  # the command line is good: flights follow
    if all_:
        click.echo(_table8(preset.lower(), seed, estimator.lower(), noise.lower()))
        return
    assert trajectory is not None
    from sim.run import fly

    result = fly(
        trajectory.upper(), chosen, get_preset(preset.lower()), seed,
        estimator=estimator.lower(), noise=noise.lower(), wire_codec=wire,
    )  # fmt: skip
    if as_json:
        click.echo(json.dumps(result.summary()))
    else:
        click.echo(_format_summary(result))
    if plot is not None:
        from sim.plot import plot_flight

        plot_flight(result, plot)
        if not as_json:
            click.echo(f"  plot written to {plot}")
    if plot_estimate is not None:
        from sim.plot import plot_estimate as draw_estimate

        draw_estimate(result, plot_estimate)
        if not as_json:
            click.echo(f"  estimate plot written to {plot_estimate}")


def _start_vector(text: str | None) -> np.ndarray | None:
    if text is None:
        return None
    try:
        values = [float(x) for x in text.split(",")]
    except ValueError:
        raise click.BadParameter(
            f"{text!r} is not a list of numbers", param_hint="--start"
        ) from None
    if len(values) != 10:
        raise click.BadParameter(
            "give N,E,D,VN,VE,VD,QX,QY,QZ,QW (10 numbers)", param_hint="--start"
        )
    s = np.zeros(13)
    s[0:10] = values
    norm = float(np.linalg.norm(s[6:10]))
    if not np.isfinite(s).all() or norm < 0.5:
        raise click.BadParameter("not finite, or the quaternion is not unit", param_hint="--start")
    s[6:10] /= norm
    return s


def _start_on(name: str, seed: int) -> tuple[np.ndarray, float]:
    """The release state on reference ``name`` (seeded offsets) and the alignment run-in [s]."""
    from mavcontract.trajectory import make_trajectory
    from sim.start import release_state

    preset = get_preset("paper")  # offsets and alignment are the same in every preset
    rng = np.random.default_rng(seed)
    return release_state(make_trajectory(name), preset.offsets, rng), preset.estimator.align_s


@cli.command()
@click.option(
    "--instance",
    type=INSTANCE,
    default=0,
    show_default=True,
    help="SITL instance N (PX4's numbering): listen on UDP 4560+N.",
)
@click.option(
    "--connect",
    default=None,
    help="Autopilot link: udpin:HOST:PORT (wait for it) or udpout:HOST:PORT "
    "[default: udpin:127.0.0.1:4560+N].",
)
@click.option(
    "--speed",
    type=SPEED,
    default="1",
    show_default=True,
    help="N times real time, or 'max' (as fast as the autopilot answers).",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="Sensor noise seed.")
@click.option(
    "--scenario",
    default="calm",
    show_default=True,
    type=click.Choice(SCENARIOS, case_sensitive=False),
    help="Disturbances: T3/T3F add the lateral gust; others are calm air.",
)
@click.option("--home", type=HomeType(), default=None, help="Home LAT,LON,ALT (default PX4's).")
@click.option(
    "--start",
    "start_text",
    default=None,
    metavar="N,E,D,VN,VE,VD,QX,QY,QZ,QW",
    help="State at release (metres from home, m/s, quaternion); default: on the ground.",
)
@click.option(
    "--start-on",
    "start_on",
    default=None,
    type=click.Choice(list(TRAJECTORIES), case_sensitive=False),
    help="Release on this reference at its t = 0 (seeded offsets, as 'sim run'), after "
    "the estimator's alignment run-in; the scenario defaults to the reference's.",
)
@click.option(
    "--run-in",
    type=float,
    default=None,
    help="Seconds of straight level run-in before the start state (launch); default 0, "
    "or the estimator's alignment time with --start-on.",
)
@click.option(
    "--noise",
    type=click.Choice(list(NOISE_PRESETS), case_sensitive=False),
    default="mems",
    show_default=True,
)
@click.option("--duration", type=float, default=math.inf, help="Stop after this much sim time [s].")
@click.option(
    "--give-up",
    type=click.FloatRange(min=0.1),
    default=10.0,
    show_default=True,
    help="Exit (code 3) after this long without a datagram from the autopilot [wall s]; "
    "a slow autopilot is waited for.",
)
@click.option(
    "--log",
    "log_path",
    type=click.Path(dir_okay=False, path_type=Path),
    default=None,
    help="Write the truth log (.npz) at exit.",
)
@CPU
@click.option("--no-lockstep", is_flag=True,
              help="Step on the clock (a finite --speed), not on actuator replies.")  # fmt: skip
@click.option(
    "--battery-wh",
    type=click.FloatRange(min=0.01, max=2000.0),
    default=None,
    help=f"Battery capacity [Wh] (default the preset's {BatteryParams().capacity_wh:g} Wh; "
    "small packs test the failsafe).",
)
@click.pass_context
def serve(
    ctx: click.Context, instance: int, connect: str | None, speed: float, seed: int, scenario: str,
    home: tuple[float, float, float] | None, start_text: str | None, start_on: str | None,
    run_in: float | None, noise: str, duration: float, give_up: float, log_path: Path | None,
    no_lockstep: bool, cpu: int | None, battery_wh: float | None,
) -> None:  # fmt: skip
    """The simulated vehicle process (PX4 HIL messages over UDP, lockstep).

    \b
    Examples:
      sim serve                                   # wait for an autopilot on 127.0.0.1:4560
      sim serve --scenario T3 --speed max --duration 30
      sim serve --battery-wh 1.5                  # a pack that empties in ~15 s of hover
      sim serve --instance 1                      # a second vehicle, on UDP 4561
    """
    start_up_begins()
    from sim.hil import ServeOptions
    from sim.serve import serve as serve_vehicle

    connect = connect or f"udpin:127.0.0.1:{sim_port(instance)}"
    if no_lockstep and math.isinf(speed):
        raise click.UsageError("--no-lockstep steps on the clock: give a finite --speed")
    try:
        parse_url(connect)
    except ValueError as exc:
        raise click.BadParameter(str(exc), param_hint="--connect") from None
    start = _start_vector(start_text)
    if start_on is not None:
        if start is not None:
            raise click.UsageError("give --start or --start-on, not both")
        start, align_s = _start_on(start_on.upper(), seed)
        run_in = align_s if run_in is None else run_in
        if ctx.get_parameter_source("scenario") is click.core.ParameterSource.DEFAULT:
            scenario = start_on
    opts = ServeOptions(
        connect=connect, speed=speed, seed=seed, scenario=scenario.upper(),
        home=Home(*home) if home else Home(), start=start, run_in_s=run_in or 0.0,
        noise=noise, duration_s=duration, give_up_s=give_up, log_path=log_path,
        lockstep=not no_lockstep, battery_wh=battery_wh, cpu=cpu,
    )  # fmt: skip
    exit_now(serve_vehicle(opts, install_signal_stop()))


def _address(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, int]:
    from sim.faultproxy import parse_address

    try:
        return parse_address(value)
    except ValueError as exc:
        raise click.BadParameter(str(exc)) from None


PROBABILITY = click.FloatRange(0.0, 1.0)


@cli.command()
@click.option(
    "--listen",
    required=True,
    callback=_address,
    metavar="HOST:PORT",
    help="Where clients send (e.g. the autopilot's --sim or --gcs udpout port).",
)
@click.option(
    "--forward",
    required=True,
    callback=_address,
    metavar="HOST:PORT",
    help="The server (e.g. the vehicle's or the ground station's udpin port).",
)
@click.option(
    "--loss",
    type=PROBABILITY,
    default=0.0,
    show_default=True,
    help="Probability a datagram is dropped.",
)
@click.option(
    "--duplicate",
    type=PROBABILITY,
    default=0.0,
    show_default=True,
    help="Probability a datagram is sent twice.",
)
@click.option(
    "--reorder",
    type=PROBABILITY,
    default=0.0,
    show_default=True,
    help="Probability a datagram is held back --reorder-ms so later ones overtake it.",
)
@click.option(
    "--reorder-ms",
    type=click.FloatRange(0.0, 60000.0, max_open=True),
    default=20.0,
    show_default=True,
)
@click.option(
    "--delay-ms",
    type=click.FloatRange(0.0, 60000.0, max_open=True),
    default=0.0,
    show_default=True,
    help="One-way delay of every datagram.",
)
@click.option(
    "--corrupt",
    type=PROBABILITY,
    default=0.0,
    show_default=True,
    help="Probability one byte of a datagram is changed.",
)
@click.option("--seed", type=SEED, default=0, show_default=True, help="Seed of the fault draws.")
@click.option(
    "--report-s",
    type=click.FloatRange(0.1),
    default=10.0,
    show_default=True,
    help="Print the counts this often [s].",
)
def proxy(
    listen: tuple[str, int], forward: tuple[str, int], loss: float, duplicate: float,
    reorder: float, reorder_ms: float, delay_ms: float, corrupt: float, seed: int,
    report_s: float,
) -> None:  # fmt: skip
    """A seeded UDP fault proxy for any SITL link, both directions (Ctrl-C stops it).

    \b
    Example (the autopilot reaches the vehicle through it):
      sim serve --connect udpin:127.0.0.1:4560
      sim proxy --listen 127.0.0.1:4561 --forward 127.0.0.1:4560 \\
                --loss 0.1 --reorder 0.1 --delay-ms 50 --seed 0
      autopilot serve --sim udpout:127.0.0.1:4561
    """
    import time

    from sim.faultproxy import FaultProxy, Faults

    faults = Faults(loss=loss, duplicate=duplicate, reorder=reorder, delay_ms=delay_ms,
                    reorder_ms=reorder_ms, corrupt=corrupt)  # fmt: skip
    fp = FaultProxy(listen, forward, faults, seed=seed)
    host, port = fp.listen_address
    click.echo(f"proxy on {host}:{port} -> {forward[0]}:{forward[1]}: {faults}")
    stop = install_signal_stop()
    report_at = [time.monotonic() + report_s]

    def pause() -> bool:  # back here to print the counts, or to stop
        return stop() or time.monotonic() >= report_at[0]

    try:
        while not stop():
            fp.run(pause)
            if not stop():
                click.echo(f"proxy: {fp.summary()}")
                report_at[0] = time.monotonic() + report_s
    finally:
        click.echo(f"proxy stopped: {fp.summary()}")
        fp.stop()


def _register_reproduce() -> None:
    from sim.reproduce.cli import reproduce

    cli.add_command(reproduce)


_register_reproduce()


def main(argv: list[str] | None = None) -> int:
    """Entry point: usage errors give one line and exit code 2, never a traceback."""
    return run_cli(cli, "sim", argv, usage_errors=(PortInUse,))


if __name__ == "__main__":
    sys.exit(main())
