"""The paper's figures, redrawn from a campaign's CSVs and traces (PNG, Agg backend).

One style throughout: the three laws keep their colours (Euler red, geometric
blue, switched green, as the paper's Figure 8), thresholds are dashed, time in
seconds, every axis labelled with its unit. Each ``fig_*`` function returns the
path it wrote; :func:`draw_all` draws whatever the campaigns in ``out`` allow.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

from autopilot.control.rotation import quat_to_euler  # noqa: E402
from autopilot.supervisor import ProactiveIndex  # noqa: E402
from mavcontract.presets import get_preset  # noqa: E402
from mavcontract.trajectory import make_trajectory  # noqa: E402
from sim.reproduce import paper  # noqa: E402
from sim.reproduce.definitions import critical_intervals  # noqa: E402
from sim.reproduce.store import ResultsError, Trace, from_results, load_rows, load_traces  # noqa: E402

__all__ = ["FIGURES", "draw_all"]

COLOURS = {
    "euler": "tab:red",
    "geometric": "tab:blue",
    "switched": "tab:green",
    "proactive": "tab:orange",
    "attitude": "tab:purple",
}
LABELS = {
    "euler": "Euler PD",
    "geometric": "geometric SE(3)",
    "switched": "switched (dual)",
    "proactive": "proactive only",
    "attitude": "attitude only",
}
plt.rcParams.update({"figure.dpi": 110, "axes.grid": True, "grid.alpha": 0.3, "font.size": 9})


def _save(fig: plt.Figure, path: Path) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
    return path


def _shade_critical(ax: plt.Axes, trajectory: str, label: bool = True) -> None:
    prm = get_preset("paper")
    for i, (a, b) in enumerate(
        critical_intervals(make_trajectory(trajectory), prm.sim.ts_s, prm.vehicle.gravity_m_s2)
    ):
        ax.axvspan(
            a, b, color="0.85", zorder=0, label="critical demand" if label and i == 0 else None
        )


def fig5_indices(out: Path, dest: Path) -> Path:
    """Figure 5: kappa_bar, j_bar and P along T1 and T1F (computed from the reference alone)."""
    prm = get_preset("paper")
    fig, axes = plt.subplots(3, 1, figsize=(7, 6), sharex=True, constrained_layout=True)
    for name, style in (("T1", "-"), ("T1F", "--")):
        traj = make_trajectory(name)
        index = ProactiveIndex(prm.supervisor, prm.sim.ts_s, prm.vehicle.gravity_m_s2)
        t = np.arange(int(round(traj.duration_s / prm.sim.ts_s))) * prm.sim.ts_s
        kb, jb, p = [], [], []
        for tk in t:
            p.append(index.update(traj.sample(float(tk)).x))
            kb.append(index.kappa_bar)
            jb.append(index.j_bar)
        for ax, y in zip(axes, (kb, jb, p), strict=True):
            ax.plot(t, y, style, lw=1.1, label=name)
    axes[0].set_ylabel("kappa_bar [-]")
    axes[1].set_ylabel("j_bar [-]")
    for ax in axes:  # T1's 5 m jump makes values of 1e10: linear below 1, log above
        ax.set_yscale("symlog", linthresh=1.0)
    axes[2].axhline(prm.supervisor.p_th, color="k", ls="--", lw=1, label="P_th")
    axes[2].set_ylabel("P [-]")
    axes[2].set_xlabel("t [s]")
    for ax in axes:
        ax.legend(fontsize=8, loc="upper left")
    axes[0].set_title("Proactive layer along T1 (as printed) and T1F (feasible)")
    return _save(fig, dest / "fig5_proactive_indices.png")


def _tilt_rate(trace: Trace) -> tuple[np.ndarray, np.ndarray]:
    tilt = np.array([max(abs(r), abs(p)) for r, p, _ in (quat_to_euler(q) for q in trace["q"])])
    return tilt, np.linalg.norm(trace["rates"], axis=1)


def fig6_confirmation(out: Path, dest: Path) -> Path:
    """Figure 6: Psi, max(|roll|, |pitch|) and |Omega| of the switched law on T3F (gust)."""
    traces = load_traces(out, "table8")
    trace = _pick(traces, "T3F", "switched")
    prm = get_preset("paper").supervisor
    tilt, rate = _tilt_rate(trace)
    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    ax.plot(trace["t"], trace["psi"], color="tab:blue", label="Psi")
    ax.plot(trace["t"], tilt, color="tab:orange", label="max(|roll|, |pitch|) [rad]")
    ax.plot(trace["t"], rate, color="tab:green", lw=0.8, label="|Omega| [rad/s]")
    ax.axhline(prm.psi_medium, color="k", ls=":", lw=1, label="medium tier")
    ax.axhline(prm.psi_high, color="k", ls="--", lw=1, label="high tier")
    _events(ax, trace)
    ax.set_xlabel("t [s]")
    ax.set_ylabel("Psi [-], angle [rad], rate [rad/s]")
    ax.set_title("Confirmation layer under the gust (T3F, switched law, seed 0)")
    ax.legend(fontsize=7, loc="upper left")
    return _save(fig, dest / "fig6_confirmation_T3F.png")


def _pick(
    traces: dict[tuple[str, str, str, str], Trace], traj: str, law: str, preset: str = "paper"
) -> Trace:
    for (t, lw, pr, _), trace in traces.items():
        if (t, lw, pr) == (traj, law, preset):
            return trace
    raise KeyError(f"no trace of {traj} {law} {preset}")


def _events(ax: plt.Axes, trace: Trace) -> None:
    marks = {"warning": ("|", "0.4"), "switch": ("^", "tab:blue"), "switch_back": ("v", "tab:red")}
    seen = set()
    for t, kind, _p, _psi, _why in trace["events"]:
        marker, colour = marks[kind]
        ax.axvline(
            t,
            color=colour,
            lw=0.7,
            ls="-" if kind != "warning" else ":",
            label=kind if kind not in seen else None,
        )
        seen.add(kind)


def fig8_tracks(out: Path, dest: Path, preset: str = "paper") -> Path:
    """Figure 8: horizontal tracks of the three laws against the reference, seed 0."""
    traces = load_traces(out, "table8")
    names = ["T1", "T2", "T3", "T4", "T1F", "T3F"]
    fig, axes = plt.subplots(2, 3, figsize=(12, 7.5), constrained_layout=True)
    for ax, name in zip(axes.flat, names, strict=True):
        ref = None
        for law in ("euler", "geometric", "switched"):
            try:
                tr = _pick(traces, name, law, preset)
            except KeyError:
                continue
            ref = tr["x_ref"]
            ax.plot(tr["x"][:, 1], tr["x"][:, 0], color=COLOURS[law], lw=1.0, label=LABELS[law])
        if ref is not None:
            ax.plot(ref[:, 1], ref[:, 0], "k--", lw=1.6, label="reference")
        ax.set_title(name)
        ax.set_xlabel("east [m]")
        ax.set_ylabel("north [m]")
        ax.set_aspect("equal", adjustable="datalim")
    axes.flat[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"Tracks of the three laws, preset {preset}, seed 0, on the EKF")
    return _save(fig, dest / f"fig8_tracks_{preset}.png")


def _bars(out: Path, dest: Path, column: str, ylabel: str, name: str, floor: bool) -> Path:
    rows = load_rows(out, "table8")
    presets = list(dict.fromkeys(rows["preset"]))
    fig, axes = plt.subplots(
        1, len(presets), figsize=(6 * len(presets), 3.8), constrained_layout=True, squeeze=False
    )
    for ax, preset in zip(axes[0], presets, strict=True):
        sub = rows[rows["preset"] == preset]
        trajs = list(dict.fromkeys(sub["trajectory"]))
        laws = ["euler", "geometric", "switched"]
        width = 0.8 / len(laws)
        x = np.arange(len(trajs))
        for i, law in enumerate(laws):
            g = sub[sub["law"] == law].groupby("trajectory")[column]
            mean = g.mean().reindex(trajs)
            std = g.std().reindex(trajs).fillna(0.0)
            ax.bar(
                x + (i - 1) * width,
                mean,
                width,
                yerr=std,
                capsize=2,
                color=COLOURS[law],
                label=LABELS[law],
            )
            theirs = paper.TABLE8.get(column, {})
            px = [j for j, t in enumerate(trajs) if t in theirs]
            ax.scatter(
                x[px] + (i - 1) * width,
                [theirs[trajs[j]][i][0] for j in px],
                marker="x",
                color="k",
                zorder=4,
                label="paper" if i == 0 else None,
            )
        if floor:
            hover = sub.groupby("trajectory")["hover_floor_kj"].mean().reindex(trajs)
            ax.scatter(x, hover, marker="_", s=600, color="k", zorder=3, label="hover floor")
        ax.set_xticks(x, trajs)
        ax.set_ylabel(ylabel)
        ax.set_title(f"preset {preset} (mean ± std over seeds)")
        if column == "rmse_m":
            ax.set_yscale("log")
        ax.legend(fontsize=7)
    return _save(fig, dest / name)


def fig9_rmse(out: Path, dest: Path) -> Path:
    """Figure 9: RMSE bars with error bars."""
    return _bars(out, dest, "rmse_m", "position RMSE [m] (log)", "fig9_rmse.png", False)


def fig10_energy(out: Path, dest: Path) -> Path:
    """Figure 10: energy bars with error bars and the hover floor."""
    return _bars(out, dest, "energy_kj", "rotor energy [kJ]", "fig10_energy.png", True)


def fig9c_cpu(out: Path, dest: Path) -> Path:
    """Figure 9c: controller + supervisor CPU per flight (the per-flight column; a loaded
    machine's figure, see benchmarks/step_cost.py for the laws' own cost)."""
    return _bars(out, dest, "cpu_ms", "controller + supervisor CPU per flight [ms]",
                 "fig9c_cpu.png", False)  # fmt: skip


def fig10_rmse_box(out: Path, dest: Path) -> Path:
    """Figure 10 (RMSE boxplot): RMSE over the seeds by path and law, paper preset."""
    rows = load_rows(out, "table8")
    rows = rows[rows["preset"] == "paper"]
    trajs = list(dict.fromkeys(rows["trajectory"]))
    laws = ["euler", "geometric", "switched"]
    fig, ax = plt.subplots(figsize=(8, 3.8), constrained_layout=True)
    width = 0.8 / len(laws)
    for i, law in enumerate(laws):
        data = [rows[(rows["trajectory"] == t) & (rows["law"] == law)]["rmse_m"] for t in trajs]
        pos = np.arange(len(trajs)) + (i - 1) * width
        box = ax.boxplot(data, positions=pos, widths=width * 0.9, patch_artist=True,
                         manage_ticks=False)  # fmt: skip
        for patch in box["boxes"]:
            patch.set_facecolor(COLOURS[law])
            patch.set_alpha(0.6)
        theirs = paper.TABLE8["rmse_m"]
        px = [j for j, t in enumerate(trajs) if t in theirs]
        ax.scatter(pos[px], [theirs[trajs[j]][i][0] for j in px], marker="x", color="k",
                   zorder=4, label="paper" if i == 0 else None)  # fmt: skip
        ax.plot([], [], color=COLOURS[law], lw=6, alpha=0.6, label=LABELS[law])
    ax.set_xticks(np.arange(len(trajs)), trajs)
    ax.set_yscale("log")
    ax.set_ylabel("position RMSE [m] (log), seeds as boxes")
    ax.set_title("RMSE over the seeds, preset paper, on the EKF")
    ax.legend(fontsize=7)
    return _save(fig, dest / "fig10_rmse_box.png")


def fig11_timeline(out: Path, dest: Path) -> Path:
    """Figure 11: switch timeline with P, Psi and thresholds (T4: none; T1F: one)."""
    traces = load_traces(out, "table8")
    prm = get_preset("paper").supervisor
    fig, axes = plt.subplots(2, 2, figsize=(11, 5.5), sharex="col", constrained_layout=True)
    for col, name in enumerate(("T4", "T1F")):
        tr = _pick(traces, name, "switched")
        ax_p, ax_s = axes[0, col], axes[1, col]
        ax_p.plot(tr["t"], tr["p"], color="tab:blue", lw=1, label="P")
        ax_p.axhline(prm.p_th, color="k", ls="--", lw=1, label="P_th")
        ax_p.axhline(prm.hysteresis * prm.p_th, color="k", ls=":", lw=1, label="0.8 P_th")
        ax_p.set_ylim(0, max(1.2, min(3.0, float(np.max(tr["p"])) * 1.1)))
        ax_s.plot(tr["t"], tr["psi"], color="tab:orange", lw=1, label="Psi")
        ax_s.axhline(prm.psi_high, color="k", ls="--", lw=1, label="Psi high")
        ax_s.axhline(prm.psi_medium, color="k", ls=":", lw=1, label="Psi medium")
        law = np.asarray(tr["law"], dtype=float)
        ax_s.fill_between(
            tr["t"],
            0,
            law * ax_s.get_ylim()[1],
            color="tab:blue",
            alpha=0.12,
            step="post",
            label="geometric in charge",
        )
        for ax in (ax_p, ax_s):
            _events(ax, tr)
            ax.legend(fontsize=7, loc="upper left")
        ax_p.set_title(
            f"{name}, switched law, seed 0: {sum(e[1] != 'warning' for e in tr['events'])} switches"
        )
        ax_p.set_ylabel("P [-]")
        ax_s.set_ylabel("Psi [-]")
        ax_s.set_xlabel("t [s]")
    return _save(fig, dest / "fig11_switch_timeline.png")


def fig12_height_error(out: Path, dest: Path) -> Path:
    """Figure 12: height error of the three rules on BRAKE with noise, seed 0."""
    traces = load_traces(out, "table9")
    fig, ax = plt.subplots(figsize=(7, 3.5), constrained_layout=True)
    _shade_critical(ax, "BRAKE")
    ax.axvspan(6.5, 7.0, color="tab:orange", alpha=0.15, label="noise burst")
    for law in ("switched", "proactive", "attitude"):
        tr = _pick(traces, "BRAKE", law)
        ax.plot(
            tr["t"],
            -(tr["x"][:, 2] - tr["x_ref"][:, 2]),
            color=COLOURS[law],
            lw=1,
            label=LABELS[law],
        )
    ax.set_xlabel("t [s]")
    ax.set_ylabel("height error [m] (up positive)")
    ax.set_title("BRAKE with measurement noise: height error, seed 0")
    ax.legend(fontsize=7)
    return _save(fig, dest / "fig12_brake_height_error.png")


def fig13_warning_timing(out: Path, dest: Path) -> Path:
    """Figure 13: P, Psi and each rule's warnings and switches on BRAKE, seed 0."""
    traces = load_traces(out, "table9")
    prm = get_preset("paper").supervisor
    laws = ("switched", "proactive", "attitude")
    fig, axes = plt.subplots(len(laws), 1, figsize=(7, 7), sharex=True, constrained_layout=True)
    for ax, law in zip(axes, laws, strict=True):
        tr = _pick(traces, "BRAKE", law)
        _shade_critical(ax, "BRAKE")
        ax.axvspan(6.5, 7.0, color="tab:orange", alpha=0.15, label="noise burst")
        ax.plot(
            tr["t"], np.minimum(tr["p"], 3.0), color="tab:blue", lw=0.9, label="P (clipped at 3)"
        )
        ax.plot(tr["t"], tr["psi"], color="tab:brown", lw=0.9, label="Psi")
        ax.axhline(prm.p_th, color="tab:blue", ls="--", lw=0.8)
        ax.axhline(prm.psi_high, color="tab:brown", ls="--", lw=0.8)
        _events(ax, tr)
        ax.set_ylabel(f"{LABELS[law]}\nindex [-]")
        ax.legend(fontsize=6, loc="upper left", ncol=3)
    axes[-1].set_xlabel("t [s]")
    axes[0].set_title("Warnings and switches on BRAKE with noise, seed 0")
    return _save(fig, dest / "fig13_brake_warning_timing.png")


def fig14_comparison(out: Path, dest: Path) -> Path:
    """Figure 14: switches, max height error, false-switch share and delay per rule."""
    rows = load_rows(out, "table9")
    laws = ["switched", "proactive", "attitude"]
    metrics = [
        ("switches", "switches per flight"),
        ("max_height_error_m", "max height error [m]"),
        ("false_switches", "false switches per flight"),
        ("delay_ms", "response delay [ms]"),
    ]
    fig, axes = plt.subplots(1, len(metrics), figsize=(12, 3.2), constrained_layout=True)
    for ax, (col, label) in zip(axes, metrics, strict=True):
        g = rows.groupby("law")[col]
        mean, std = g.mean().reindex(laws), g.std().reindex(laws).fillna(0.0)
        ax.bar(range(len(laws)), mean, yerr=std, capsize=3, color=[COLOURS[lw] for lw in laws])
        ax.set_xticks(range(len(laws)), [LABELS[lw] for lw in laws], rotation=20)
        ax.set_ylabel(label)
    fig.suptitle("BRAKE with measurement noise: the three rules (mean ± std over seeds)")
    return _save(fig, dest / "fig14_brake_comparison.png")


def fig_table6(out: Path, dest: Path) -> Path:
    """Table 6 as curves: false-switch rate, delay and score S over P_th."""
    rows = load_rows(out, "table6")
    from sim.reproduce.tables import summarise

    s = summarise("table6", rows)
    fig, axes = plt.subplots(1, 3, figsize=(12, 3.2), constrained_layout=True)
    for law, g in s.groupby("law"):
        for ax, col in zip(axes, ("false_per_min", "delay_ms", "score"), strict=True):
            ax.plot(g["p_th"], g[col], "o-", color=COLOURS[str(law)], label=LABELS[str(law)])
    for ax, label in zip(
        axes, ("false switches [1/min]", "response delay [ms]", "score S [-]"), strict=True
    ):
        ax.set_xlabel("P_th [-]")
        ax.set_ylabel(label)
        ax.axvline(0.65, color="k", ls=":", lw=1)
        ax.legend(fontsize=7)
    fig.suptitle("P_th calibration on BRAKE with measurement noise")
    return _save(fig, dest / "fig_table6_p_th_sweep.png")


#: figure -> (the result file it needs under OUT, how to draw it). The traces (the
#: seed-0 histories) are not committed (``.gitignore``): a fresh clone draws the
#: figures its CSVs allow, and ``sim reproduce table8``/``table9`` make the rest.
FIGURES: dict[str, tuple[str | None, Callable[[Path, Path], Path]]] = {
    "fig5": (None, fig5_indices),
    "fig6": ("table8_traces.npz", fig6_confirmation),
    "fig8": ("table8_traces.npz", fig8_tracks),
    "fig9": ("table8.csv", fig9_rmse),
    "fig9c": ("table8.csv", fig9c_cpu),
    "fig10": ("table8.csv", fig10_energy),
    "fig10box": ("table8.csv", fig10_rmse_box),
    "fig11": ("table8_traces.npz", fig11_timeline),
    "fig12": ("table9_traces.npz", fig12_height_error),
    "fig13": ("table9_traces.npz", fig13_warning_timing),
    "fig14": ("table9.csv", fig14_comparison),
    "table6": ("table6.csv", fig_table6),
}


def draw_all(out: Path) -> tuple[list[Path], dict[str, str]]:
    """Every figure whose results are in ``out``, written to ``out/figures``; and the
    figures left out, each with the file it needs."""
    dest = out / "figures"
    written, skipped = [], {}
    for name, (needs, draw) in FIGURES.items():
        if needs is None or (out / needs).exists():
            written.append(_drawn(name, draw, out, dest))
        else:
            skipped[name] = needs
    tuned = (out / "table8.csv").exists() and "tuned" in set(
        pd.read_csv(out / "table8.csv")["preset"]
    )
    if tuned and (out / "table8_traces.npz").exists():
        written.append(_drawn("fig8", lambda o, d: fig8_tracks(o, d, "tuned"), out, dest))
    return written, skipped


def _drawn(name: str, draw: Callable[[Path, Path], Path], out: Path, dest: Path) -> Path:
    """``draw(out, dest)``; a result file it cannot read is a ``ResultsError`` naming it."""
    try:
        return from_results(f"figure {name} cannot be drawn", out, lambda: draw(out, dest))
    except ResultsError:
        plt.close("all")
        raise
