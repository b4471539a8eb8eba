"""gcs fly end to end: SITL in lockstep, a T1-T4 mission, switch events, a tlog others can read."""

from __future__ import annotations

import shutil
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import Flight

GCS = [sys.executable, "-m", "gcs.cli"]
MAVLOGDUMP = shutil.which("mavlogdump.py") or str(Path(sys.executable).parent / "mavlogdump.py")


def test_gcs_fly_t3_completes_with_switches_and_a_tlog(t3_flight: Flight) -> None:
    assert t3_flight.returncode == 0, t3_flight.output
    summary, tlog = t3_flight.summary, t3_flight.tlog
    assert summary["completed"] and summary["switches"] >= 1
    assert any(e.startswith("switch ") for e in summary["events"])
    assert isinstance(summary["rmse_m"], float) and 0.0 < summary["rmse_m"] < 2.0
    assert isinstance(summary["energy_kj"], float) and summary["energy_kj"] > 0.0
    assert tlog.stat().st_size > 10_000
    if not Path(MAVLOGDUMP).exists():
        pytest.skip("mavlogdump.py not installed")
    dump = subprocess.run([sys.executable, MAVLOGDUMP, "--types", "STATUSTEXT,NAMED_VALUE_FLOAT",
                           str(tlog)], capture_output=True, text=True, timeout=120)  # fmt: skip
    assert dump.returncode == 0, dump.stderr
    assert "STATUSTEXT" in dump.stdout and "switch t=" in dump.stdout
    assert "NAMED_VALUE_FLOAT" in dump.stdout and "Psi" in dump.stdout


@pytest.mark.parametrize("target", ["T9", "nope.waypoints"])
def test_gcs_fly_bad_target_is_a_usage_error(tmp_path: Path, target: str) -> None:
    """Neither a trajectory (they are listed) nor a file: one line, exit 2."""
    out = subprocess.run([*GCS, "fly", str(tmp_path / target) if "." in target else target],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 2 and "Traceback" not in out.stderr
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "neither a trajectory" in lines[0] and "nor a file" in lines[0]
    assert "T1, T2, T3, T4" in lines[0]
