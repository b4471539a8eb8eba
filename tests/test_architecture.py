"""Which package may import which: the process lines of DESIGN.md, checked on the code.

The vehicle process (``sim serve``) and every ground tool know the autopilot
only through MAVLink, so importing them must load no ``autopilot`` module;
the autopilot loads nothing of ``sim`` or ``gcs``; the contract package
imports only its declared dependencies. Each check runs in a fresh
interpreter, so what one test imported cannot hide what another needs.
"""

from __future__ import annotations

import ast
import json
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
HEAVY = ("scipy.stats", "filterpy", "numba", "dask", "pandas", "matplotlib")


def _loaded(code: str) -> list[str]:
    """The modules in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = code + "\nimport json, sys\nprint(json.dumps(sorted(sys.modules)))\n"
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True,
                         timeout=120, cwd=ROOT, check=True)  # fmt: skip
    return list(json.loads(out.stdout.strip().splitlines()[-1]))


def _of(modules: list[str], *packages: str) -> list[str]:
    return [m for m in modules if m.split(".")[0] in packages or m in packages]


def _package_modules(package: str) -> list[str]:
    return sorted(
        ".".join(p.relative_to(ROOT).with_suffix("").parts).removesuffix(".__init__")
        for p in (ROOT / package).rglob("*.py")
    )


VEHICLE_PROCESS = ["sim.cli", "sim.hil", "sim.serve", "sim.start", "sim.battery", "sim.faultproxy"]
GROUND_TOOLS = [m for m in _package_modules("gcs") if m != "gcs.__main__"]


def test_the_vehicle_process_loads_no_autopilot_module() -> None:
    code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n"
                                          for m in VEHICLE_PROCESS)  # fmt: skip
    assert _of(_loaded(code), "autopilot", "gcs") == []


def test_no_ground_tool_loads_an_autopilot_module() -> None:
    code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n"
                                          for m in GROUND_TOOLS)  # fmt: skip
    assert _of(_loaded(code), "autopilot") == []


def test_the_autopilot_loads_no_sim_or_gcs_module() -> None:
    mods = [m for m in _package_modules("autopilot") if not m.endswith("__main__")]
    code = "import importlib\n" + "".join(f"importlib.import_module({m!r})\n" for m in mods)
    assert _of(_loaded(code), "sim", "gcs") == []


def _imported_tops(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    tops: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            tops |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            tops.add(node.module.split(".")[0])
    return tops


def test_the_contract_imports_only_its_declared_dependencies() -> None:
    stdlib = set(sys.stdlib_module_names)
    allowed = stdlib | {"mavcontract", "pymavlink", "fastcrc", "pymap3d", "numpy"}
    for path in sorted((ROOT / "mavcontract").rglob("*.py")):
        extra = _imported_tops(path) - allowed
        if path.name == "process.py":
            extra -= {"click"}  # the command-line options every process shares
        assert extra == set(), f"{path.relative_to(ROOT)} imports {sorted(extra)}"


@pytest.mark.parametrize("command", [
    ["gcs", "--help"], ["sim", "--help"], ["autopilot", "--help"],
    ["gcs", "param", "list", "--help"],
    # no vehicle there: it waits 0.3 s and fails (exit 1), having loaded what it needs
    ["gcs", "param", "list", "--connect", "udpin:127.0.0.1:0", "--timeout", "0.3"],
])  # fmt: skip
def test_help_loads_no_heavy_library(command: list[str]) -> None:
    prog, *args = command
    entry = {"gcs": "gcs.cli", "sim": "sim.cli", "autopilot": "autopilot.cli"}[prog]
    code = (f"import sys, contextlib, io\nimport {entry} as m\n"
            f"with contextlib.redirect_stdout(io.StringIO()):\n"
            f"    code = m.main({args!r})\n")  # fmt: skip
    loaded = _loaded(code)
    heavy = [m for m in loaded if any(m == h or m.startswith(h + ".") for h in HEAVY)]
    assert heavy == [], f"{' '.join(command)} loads {sorted({m.split('.')[0] for m in heavy})}"


def test_gcs_help_loads_neither_pymavlink_nor_numpy() -> None:
    # `gcs --help` lists the commands from their docstrings: what a command needs is
    # imported when it runs (the start-up is then click's alone)
    code = ("import contextlib, io\nimport gcs.cli as m\n"
            "with contextlib.redirect_stdout(io.StringIO()) as out:\n"
            "    assert m.main(['--help']) == 0\n"
            "assert 'signing' in out.getvalue() and 'sitl' in out.getvalue()\n")  # fmt: skip
    loaded = _loaded(code)
    codec = ("pymavlink", "fastcrc", "numpy", "pymap3d")
    assert [m for m in loaded if m.split(".")[0] in codec] == []


def test_the_autopilot_and_the_vehicle_start_without_scipy_stats_or_filterpy() -> None:
    # the two SITL processes start for every flight; scipy.stats (loaded by filterpy's
    # package) alone took about 0.8 s of the autopilot's start. filterpy checks the
    # EKF in the tests (test_estimation), it is not needed to fly.
    for entry in ("autopilot.serve", "sim.serve"):
        loaded = _loaded(f"import {entry}")
        slow = [m for m in loaded if m.split(".")[0] == "filterpy" or m.startswith("scipy.stats")]
        assert slow == [], f"{entry} loads {sorted(slow)[:5]}"
