"""The flight picture: track vs reference, P and Psi with thresholds, active law.

One figure holds the paper's Figures 5, 6, 8 and 11 for one flight. Drawn with
matplotlib's Agg backend (no display needed).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mavcontract.presets import SupervisorParams, get_preset  # noqa: E402

if TYPE_CHECKING:
    from sim.run import FlightResult

__all__ = ["FlightTraces", "draw_flight", "plot_flight"]


@dataclass
class FlightTraces:
    """What the flight picture shows, as plain arrays (world NED, seconds)."""

    title: str
    x: np.ndarray  # (N, 3) flown position
    x_ref: np.ndarray  # (N, 3) reference
    t: np.ndarray  # (M,) times of p, psi, law [s]
    p: np.ndarray  # (M,) proactive index
    psi: np.ndarray  # (M,) attitude risk
    law: np.ndarray  # (M,) 0 euler, 1 geometric
    warnings: list[float]  # warning event times [s]
    prm: SupervisorParams  # the thresholds drawn


def _enu(a: np.ndarray) -> np.ndarray:
    """NED (N, 3) to ENU for display (east, north, up)."""
    return np.stack([a[:, 1], a[:, 0], -a[:, 2]], axis=1)


def plot_flight(result: FlightResult, path: Path | str) -> None:
    """Write the PNG for ``result`` to ``path``."""
    log = result.log
    title = (
        f"{result.trajectory}, law {result.law}, preset {result.preset}\n"
        f"RMSE {result.rmse_m:.3f} m, energy {result.energy_kj:.2f} kJ "
        f"(floor {result.hover_floor_kj:.2f}), {result.switches} switches"
    )
    warnings = [e.t for e in result.events if e.kind == "warning"]
    draw_flight(FlightTraces(title, log.x, log.x_ref, log.t, log.p, log.psi, log.law, warnings,
                             get_preset(result.preset).supervisor), path)  # fmt: skip


def draw_flight(log: FlightTraces, path: Path | str) -> None:
    """Write the flight picture of ``log`` to ``path`` (PNG)."""
    prm = log.prm
    fig = plt.figure(figsize=(12, 7.5), constrained_layout=True)
    grid = fig.add_gridspec(3, 2, width_ratios=[1.1, 1.3], height_ratios=[1, 1, 0.35])
    ax3 = fig.add_subplot(grid[:, 0], projection="3d")
    ref, x = _enu(log.x_ref), _enu(log.x)
    ax3.plot(ref[:, 0], ref[:, 1], ref[:, 2], "k--", lw=1.5, label="reference")
    ax3.plot(x[:, 0], x[:, 1], x[:, 2], color="tab:green", lw=1.2, label="flown")
    ax3.set_xlabel("east [m]")
    ax3.set_ylabel("north [m]")
    ax3.set_zlabel("up [m]")
    ax3.set_aspect("equal")  # one metre is one metre on every axis: a wobble looks its size
    ax3.legend(loc="upper left")
    ax3.set_title(log.title)

    ax_p = fig.add_subplot(grid[0, 1])
    ax_p.plot(log.t, log.p, color="tab:blue", lw=1.0, label="P")
    ax_p.axhline(prm.p_th, color="tab:red", ls="--", lw=1, label=f"P_th = {prm.p_th}")
    ax_p.axhline(
        prm.hysteresis * prm.p_th, color="tab:orange", ls=":", lw=1,
        label=f"{prm.hysteresis} P_th",
    )  # fmt: skip
    ax_p.set_ylabel("proactive index P [-]")
    top = max(1.5 * prm.p_th, float(np.percentile(log.p, 99)) * 1.2 if log.p.size else 1.0)
    ax_p.set_ylim(0, top)
    ax_p.legend(loc="upper left", fontsize=8)
    ax_p.grid(alpha=0.3)

    ax_s = fig.add_subplot(grid[1, 1], sharex=ax_p)
    ax_s.plot(log.t, log.psi, color="tab:purple", lw=1.0, label="Psi")
    ax_s.axhline(prm.psi_high, color="tab:red", ls="--", lw=1, label=f"high {prm.psi_high}")
    ax_s.axhline(prm.psi_medium, color="tab:orange", ls=":", lw=1, label=f"medium {prm.psi_medium}")
    ax_s.set_ylabel("attitude risk Psi [-]")
    ax_s.legend(loc="upper left", fontsize=8)
    ax_s.grid(alpha=0.3)

    ax_l = fig.add_subplot(grid[2, 1], sharex=ax_p)
    ax_l.fill_between(log.t, 0, log.law, step="post", color="tab:blue", alpha=0.5, lw=0)
    ax_l.set_yticks([0, 1], ["euler", "geometric"])
    ax_l.set_ylim(-0.1, 1.1)
    ax_l.set_xlabel("time [s]")
    ax_l.set_ylabel("law")
    for t in log.warnings:
        for ax in (ax_p, ax_s):
            ax.axvline(t, color="gray", lw=0.6, alpha=0.6)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_estimate(result: FlightResult, path: Path | str) -> None:
    """Write a PNG of the EKF against truth: position, velocity and attitude errors."""
    from sim.run import attitude_error_rad

    log = result.log
    if log.estimate is None:
        raise ValueError("this flight was flown on true state: there is no estimate to plot")
    est, truth = log.estimate, log.state
    fig, axes = plt.subplots(4, 1, figsize=(10, 8), sharex=True, constrained_layout=True)
    names = ("north", "east", "down")
    for i, name in enumerate(names):
        axes[0].plot(log.t, truth[:, i], lw=1.2, label=f"{name} truth")
        axes[0].plot(log.t, est[:, i], "--", lw=1.0, label=f"{name} EKF")
    axes[0].set_ylabel("position [m]")
    axes[0].legend(ncol=3, fontsize=8)
    for i, name in enumerate(names):
        axes[1].plot(log.t, est[:, i] - truth[:, i], lw=1.0, label=name)
    axes[1].set_ylabel("position error [m]")
    axes[1].legend(ncol=3, fontsize=8)
    for i, name in enumerate(names):
        axes[2].plot(log.t, est[:, 3 + i] - truth[:, 3 + i], lw=1.0, label=name)
    axes[2].set_ylabel("velocity error [m/s]")
    axes[2].legend(ncol=3, fontsize=8)
    att = np.degrees(attitude_error_rad(est[:, 6:10], truth[:, 6:10]))
    axes[3].plot(log.t, att, color="tab:purple", lw=1.0)
    axes[3].set_ylabel("attitude error [deg]")
    axes[3].set_xlabel("time [s]")
    for ax in axes:
        ax.grid(alpha=0.3)
    fig.suptitle(
        f"EKF vs truth: {result.trajectory}, law {result.law}, {result.noise} sensors, "
        f"seed {result.seed} (RMSE {result.est_pos_rmse_m:.3f} m, "
        f"{result.est_vel_rmse_m_s:.3f} m/s, {result.est_att_rmse_deg:.2f} deg)"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)
