"""The SITL's two processes share one CPU (gcs.cpus): chosen, applied, refused."""

from __future__ import annotations

import os
import subprocess
import sys
import time
from collections.abc import Callable

import pytest
from hypothesis import given
from hypothesis import strategies as st

from gcs.cpus import allowed_cpus, choose_cpu, idle_ticks
from gcs.sitl import Sitl, SitlConfig

needs_affinity = pytest.mark.skipif(not hasattr(os, "sched_getaffinity"),
                                    reason="no CPU affinity on this OS")  # fmt: skip

STAT = """cpu  100 0 50 1000 10 0 0 0 0 0
cpu0 60 0 30 400 5 0 0 0 0 0
cpu1 40 0 20 600 5 0 0 0 0 0
intr 12345
"""


def test_idle_ticks_read_per_cpu_idle_and_iowait() -> None:
    assert idle_ticks(STAT) == {0: 405, 1: 605}


@given(st.text())
def test_idle_ticks_never_raise(text: str) -> None:
    ticks = idle_ticks(text)
    assert all(isinstance(c, int) and v >= 0 for c, v in ticks.items())


@needs_affinity
def test_choices_any_a_number_and_a_cpu_not_allowed() -> None:
    cpus = allowed_cpus()
    assert choose_cpu("any") is None
    assert choose_cpu(str(cpus[-1])) == cpus[-1]
    with pytest.raises(ValueError, match="not one this process may use"):
        choose_cpu(str(max(cpus) + 1))
    assert choose_cpu("auto") in cpus


def test_auto_takes_the_least_busy_cpu_the_highest_on_a_tie(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr("gcs.cpus.allowed_cpus", lambda: [0, 1, 2])

    def reads(*texts: str) -> Callable[[], str]:
        it = iter(texts)
        return lambda: next(it)

    before = "cpu0 0 0 0 100 0\ncpu1 0 0 0 100 0\ncpu2 0 0 0 100 0\n"
    busy_2 = "cpu0 0 0 0 105 0\ncpu1 0 0 0 102 1\ncpu2 5 0 0 100 0\n"  # idle 5, 3, 0
    assert choose_cpu("auto", reads(before, busy_2)) == 0
    tie = "cpu0 0 0 0 105 0\ncpu1 0 0 0 105 0\ncpu2 0 0 0 105 0\n"
    assert choose_cpu("auto", reads(before, tie)) == 2
    assert choose_cpu("auto", lambda: (_ for _ in ()).throw(OSError())) is None  # unreadable


def _affinities(sitl: Sitl) -> dict[str, set[int]]:
    return {name: os.sched_getaffinity(p.pid) for name, p in sitl.procs.items()}


@needs_affinity
@pytest.mark.parametrize("choice", ["auto", "any"])
def test_the_two_processes_share_the_cpu_chosen(udp_port: int, choice: str) -> None:
    cfg = SitlConfig(fly="none", speed="1", gcs=[f"udpout:127.0.0.1:{udp_port}"], cpu=choice)
    with Sitl(cfg) as sitl:
        # both have started serving (the vehicle heard the autopilot) before looking
        assert sitl.wait_for("autopilot", "waiting for a ground station", timeout_s=60.0)
        assert sitl.wait_for("sim", "waiting for the autopilot", timeout_s=60.0)
        time.sleep(0.5)
        seen = _affinities(sitl)
    if choice == "any":
        assert seen["sim"] == seen["autopilot"] == set(allowed_cpus())
    else:
        assert sitl.cpu is not None and seen["sim"] == seen["autopilot"] == {sitl.cpu}


def test_a_cpu_not_allowed_is_a_usage_error() -> None:
    out = subprocess.run([sys.executable, "-m", "gcs.cli", "sitl", "--cpu", "4096"],
                         capture_output=True, text=True, timeout=60)  # fmt: skip
    assert out.returncode == 2 and "--cpu" in out.stderr and "Traceback" not in out.stderr
    assert len(out.stderr.strip().splitlines()) == 1, out.stderr


@pytest.mark.skipif(len(allowed_cpus()) < 2, reason="needs two CPUs to keep one free")
def test_keep_off_moves_every_thread_off_the_pairs_cpu() -> None:
    # in a fresh interpreter: the mask of the test process itself stays as it is
    code = (
        "import os, threading\n"
        "from gcs.cpus import allowed_cpus, keep_off\n"
        "seen = {}\n"
        "go = threading.Event()\n"
        "def worker():\n"
        "    go.wait(5)\n"
        "    seen['thread'] = os.sched_getaffinity(0)\n"
        "t = threading.Thread(target=worker); t.start()  # started before, as the tlog recorder\n"
        "cpu = allowed_cpus()[-1]\n"
        "keep_off(cpu)\n"
        "go.set(); t.join(5)\n"
        "assert cpu not in os.sched_getaffinity(0), os.sched_getaffinity(0)\n"
        "assert cpu not in seen['thread'], seen\n"
        "keep_off(None)  # the OS places the pair: nothing to keep off\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "ok", out.stderr


def test_auto_measures_from_an_early_sample(monkeypatch: pytest.MonkeyPatch) -> None:
    # gcs fly reads /proc/stat as it starts; the choice then reads it once more, waiting
    # only what is left of SAMPLE_S: two reads in all, the early one first
    from gcs import cpus

    monkeypatch.setattr("gcs.cpus.allowed_cpus", lambda: [0, 1])
    monkeypatch.setattr("gcs.cpus._early", None)
    texts = iter(
        [
            "cpu0 0 0 0 100 0\ncpu1 0 0 0 100 0\n",  # at the command's start
            "cpu0 9 0 0 100 0\ncpu1 0 0 0 109 0\n",
        ]
    )  # at the choice: cpu0 was busy
    monkeypatch.setattr("gcs.cpus._read_stat", lambda: next(texts))
    waits: list[float] = []
    monkeypatch.setattr("gcs.cpus.time.sleep", waits.append)
    cpus.sample_now()
    assert cpus.choose_cpu("auto") == 1
    assert len(waits) == 1 and 0.0 <= waits[0] <= cpus.SAMPLE_S
    assert next(texts, None) is None  # both reads used, no third
