"""Small things a PX4/ArduPilot user trips on (issue 14, item 7): versions, usage errors,
where a tuned value comes from."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from importlib.metadata import version

import pytest

from mavcontract.presets import PRESETS, source_of, spec_of


def _run(*argv: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", *argv], capture_output=True, text=True,
                          timeout=120)  # fmt: skip


@pytest.mark.parametrize(("module", "prog"), [("gcs.cli", "gcs"), ("sim.cli", "sim"),
                                              ("autopilot.cli", "autopilot")])  # fmt: skip
def test_every_command_has_a_version_from_the_package_metadata(module: str, prog: str) -> None:
    out = _run(module, "--version")
    assert out.returncode == 0, out.stderr
    assert out.stdout.strip() == f"{prog}, version {version('dualswitch-autopilot')}"


@pytest.mark.parametrize("argv", [
    ["sim.cli", "run", "T2", "--all"],  # T2 would be silently ignored
    ["gcs.cli", "fly", "T1", "--connect", "bogus:1:2", "--timeout", "1"],
    ["gcs.cli", "arm", "--connect", "bogus:1:2", "--timeout", "1"],
    ["gcs.cli", "sitl", "--preset", "nosuch", "--no-tlog"],
    ["gcs.cli", "fly", "T1", "--connect", "udpin:127.0.0.1:9", "--preset", "tuned"],
])  # fmt: skip
def test_usage_mistakes_are_one_line_and_exit_2(argv: list[str]) -> None:
    out = _run(*argv)
    assert out.returncode == 2, out.stdout + out.stderr
    # (a cold kernel cache adds its one-line notice first: not an error)
    lines = [line for line in out.stderr.strip().splitlines() if "compiling" not in line]
    assert len(lines) == 1 and "error" in lines[0] and "Traceback" not in out.stderr, lines


def test_presets_ignore_case_everywhere() -> None:
    for argv in (["autopilot.cli", "presets", "--preset", "TUNED"],
                 ["sim.cli", "run", "--help"]):  # fmt: skip
        out = _run(*argv)
        assert out.returncode == 0, out.stderr
    sitl_help = _run("gcs.cli", "fly", "--help").stdout
    assert "--preset" in sitl_help and "--noise" in sitl_help and "--home" in sitl_help


def _fields(preset_name: str) -> list[tuple[str, str, object, object]]:
    p, paper = PRESETS[preset_name], PRESETS["paper"]
    out = []
    for g in dataclasses.fields(p):
        group = getattr(p, g.name)
        if dataclasses.is_dataclass(group):
            for f in dataclasses.fields(group):
                out.append((g.name, f.name, getattr(group, f.name),
                            getattr(getattr(paper, g.name), f.name)))  # fmt: skip
    return out


@pytest.mark.parametrize("name", list(PRESETS))
def test_a_value_that_departs_from_the_paper_names_its_own_source(name: str) -> None:
    """The field's source (Sec. 3.2...) belongs to the paper's value; a preset's own value
    says it is ours."""
    for group, field, value, paper_value in _fields(name):
        source = source_of(PRESETS[name], group, field)
        if value != paper_value:
            assert source.startswith("ours") and "Sec." not in source, (group, field, source)
        else:
            assert source == spec_of(getattr(PRESETS[name], group), field)["source"]


def test_autopilot_presets_tuned_does_not_credit_the_paper() -> None:
    out = _run("autopilot.cli", "presets", "--preset", "tuned").stdout
    row = next(line for line in out.splitlines() if line.split()[:1] == ["kp_xy"])
    assert "6.25" in row and "Sec. 3.2" not in row and "ours (tuned)" in row


def test_readme_parameter_counts_are_the_declarations() -> None:
    """Every "N parameters" the README says is ``len(PARAMETERS)`` (it said 29 once)."""
    import re
    from pathlib import Path

    from mavcontract.presets import PARAMETERS

    text = (Path(__file__).resolve().parents[1] / "README.md").read_text()
    counts = [int(n) for n in re.findall(r"\b(\d+) (?:ground-station )?parameters\b", text)]
    assert counts and set(counts) == {len(PARAMETERS)}, counts
