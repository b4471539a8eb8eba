"""``kernels_cold``: a command knows, from the files alone, that its first call will compile."""

from __future__ import annotations

import hashlib
import os
import subprocess
import sys
from pathlib import Path

import pytest

from mavcontract.process import COMPILING, kernels_cold, say_if_compiling

KERNEL = "from numba import njit\n\n\n@njit(cache=True)\ndef f(x):\n    return x\n"


def _package(tmp: Path) -> Path:
    pkg = tmp / "pkg"
    pkg.mkdir()
    (pkg / "plain.py").write_text("X = 1\n")  # no kernel: never cold
    # a mention in a docstring is no kernel either (mavcontract/process.py has one)
    (pkg / "mention.py").write_text('"""Kernels are ``@njit(cache=True)``."""\n')
    (pkg / "kern.py").write_text(KERNEL)
    return pkg


def test_cold_until_the_index_is_newer_than_the_source(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _package(tmp_path)
    assert kernels_cold(pkg)
    index = pkg / "__pycache__" / "kern.f-4.py311.nbi"
    index.parent.mkdir()
    index.write_bytes(b"")
    src_time = (pkg / "kern.py").stat().st_mtime
    os.utime(index, (src_time + 1, src_time + 1))
    assert not kernels_cold(pkg)
    os.utime(pkg / "kern.py", (src_time + 2, src_time + 2))  # the source changed since
    assert kernels_cold(pkg)


def test_numba_cache_dir_is_where_the_index_is_looked_for(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    pkg = _package(tmp_path)
    cache = tmp_path / "cache" / "deep" / "pkg"
    cache.mkdir(parents=True)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "cache"))
    assert kernels_cold(pkg)
    (cache / "kern.f-4.py311.nbi").write_bytes(b"")
    assert not kernels_cold(pkg)


def test_it_is_said_once_and_only_when_cold(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _package(tmp_path)
    said: list[str] = []
    say_if_compiling(said.append, pkg)
    assert said == [COMPILING]
    (pkg / "kern.py").write_text("X = 2\n")  # no kernel left
    say_if_compiling(said.append, pkg)
    assert said == [COMPILING]


def test_a_module_path_is_checked_alone(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # the vehicle process checks sim's modules but sim.stretch (in-process flights only)
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _package(tmp_path)
    assert kernels_cold(pkg / "kern.py") and kernels_cold(pkg)
    assert not kernels_cold(pkg / "plain.py", pkg / "mention.py")


def test_an_index_holding_the_sources_digest_is_warm_whatever_the_times(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    # numba stamps an index with the SHA-256 of the source: a checkout that rewrites an
    # unchanged file (a newer modification time) leaves its cache warm
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _package(tmp_path)
    src = pkg / "kern.py"
    index = pkg / "__pycache__" / "kern.f-4.py311.nbi"
    index.parent.mkdir()
    index.write_bytes(b"version" + hashlib.sha256(src.read_bytes()).digest() + b"overloads")
    t = src.stat().st_mtime
    os.utime(index, (t - 10.0, t - 10.0))
    assert not kernels_cold(pkg)
    src.write_text(KERNEL + "# another source, another digest\n")
    os.utime(index, (t - 10.0, t - 10.0))
    assert kernels_cold(pkg)


def test_the_installed_numba_agrees(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    # a real kernel compiled into its cache: warm; its file rewritten unchanged: warm still;
    # changed: cold until its next call compiles it again
    monkeypatch.delenv("NUMBA_CACHE_DIR", raising=False)
    pkg = _package(tmp_path)
    call = [sys.executable, "-c", "import kern; kern.f(1)"]

    def compile_it() -> None:
        subprocess.run(call, cwd=pkg, check=True, timeout=120, capture_output=True)

    assert kernels_cold(pkg)
    compile_it()
    assert not kernels_cold(pkg)
    src = pkg / "kern.py"
    src.write_bytes(src.read_bytes())  # as a checkout rewrites it: newer, the same
    later = src.stat().st_mtime + 60.0
    os.utime(src, (later, later))
    assert not kernels_cold(pkg)
    src.write_text(KERNEL.replace("return x", "return x + 1"))
    os.utime(src, (later + 60.0, later + 60.0))
    assert kernels_cold(pkg)
    compile_it()
    assert not kernels_cold(pkg)


def test_the_vehicle_process_checks_the_kernels_it_loads() -> None:
    # sim serve looks at its own modules' caches: the vehicle's, not sim.stretch's (in
    # process flights only, never compiled by the vehicle), in a fresh interpreter
    code = "from sim.serve import _loaded; print(' '.join(p.name for p in _loaded('sim')))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         timeout=60, check=True).stdout.split()  # fmt: skip
    assert {"vehicle.py", "sensors.py", "world.py"} <= set(out) and "stretch.py" not in out
