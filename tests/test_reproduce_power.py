"""The endurance and motor-adjustment measures of sim.reproduce.power."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import given, settings
from hypothesis import strategies as st

from mavcontract.presets import get_preset
from sim.battery import Battery
from sim.reproduce.power import (
    LAWS,
    PATHS,
    adjustment_rate_hz,
    hover_endurance_min,
    mean_power_w,
    measure,
    power_block,
    save,
)


def test_adjustment_rate_counts_steps_over_the_threshold() -> None:
    steady = np.full((100, 4), 9.3)
    assert adjustment_rate_hz(steady, 0.01, 0.2) == 0.0
    # every other step one rotor moves by 0.3 N: 50 changes over 1 s
    rotors = steady.copy()
    rotors[1::2, 2] += 0.3
    assert adjustment_rate_hz(rotors, 0.01, 0.2) == 99.0  # each step differs from the last
    assert adjustment_rate_hz(rotors, 0.01, 0.5) == 0.0
    rotors = steady.copy()
    rotors[50:, 0] += 1.0  # one step
    assert adjustment_rate_hz(rotors, 0.01, 0.2) == 1.0


@settings(deadline=None)  # a shared machine: wall time per example is not the point
@given(st.floats(0.5, 19.0), st.integers(2, 50))
def test_constant_thrust_power_and_endurance_follow_the_battery(f: float, n: int) -> None:
    prm = get_preset("paper").battery
    bat = Battery(prm)
    rotors = np.full((n, 4), f)
    power = mean_power_w(rotors)
    assert np.isclose(power, bat.rotor_power_w(rotors[0]) + prm.avionics_w)
    # one drain step of the battery draws exactly that power
    bat.drain(rotors[0], 1.0, armed=True)
    assert np.isclose(bat.power_w, power)


def test_hover_endurance_empties_the_pack_in_simulation() -> None:
    veh, prm = get_preset("paper").vehicle, get_preset("paper").battery
    power, minutes = hover_endurance_min()
    bat = Battery(prm)
    hover = np.full(4, veh.hover_thrust_n / 4.0)
    steps = int(minutes * 60.0 / 1.0)
    for _ in range(steps - 1):
        bat.drain(hover, 1.0, armed=True)
    assert bat.remaining > 0.0
    bat.drain(hover, 2.0, armed=True)
    assert bat.remaining == 0.0
    assert np.isclose(bat.power_w, power)


def test_the_block_is_rendered_from_the_flights_csv(tmp_path: Path) -> None:
    rows = measure(1)
    assert len(rows) == len(PATHS) * len(LAWS)
    assert all(r["power_w"] >= hover_endurance_min()[0] * 0.99 for r in rows)
    save(tmp_path, rows, "abc1234")
    block = power_block(tmp_path)
    assert "means over seeds 0-0" in block and "(18 flights, commit abc1234)" in block
    t2 = next(r for r in rows if r["trajectory"] == "T2" and r["law"] == "geometric")
    assert f"| T2 | geometric | {t2['power_w']:.0f} | {t2['energy_kj']:.2f} |" in block
    # the block reads the file, not the flights: a changed row changes the table
    frame = pd.read_csv(tmp_path / "power.csv")
    frame.loc[(frame["trajectory"] == "T2") & (frame["law"] == "geometric"), "power_w"] = 999.0
    frame.to_csv(tmp_path / "power.csv", index=False)
    assert "| T2 | geometric | 999 |" in power_block(tmp_path)


def test_the_block_says_which_preset_and_estimator_flew(tmp_path: Path) -> None:
    rows = [r for r in measure(1, "tuned", "truth") if r["trajectory"] == "T2"]
    assert {(r["preset"], r["estimator"]) for r in rows} == {("tuned", "truth")}
    save(tmp_path, rows, "abc1234")
    block = power_block(tmp_path)
    assert "means over seeds 0-0, tuned preset, true state." in block
    assert "`sim reproduce power --seeds 1 --preset tuned --estimator truth`" in block
