"""The serve commands' start-up runs without the cyclic collector; once it is over
the collector runs again (a flight's reference cycles are freed) and what the
start-up made is frozen. In a fresh interpreter: the test process keeps its own."""

from __future__ import annotations

import subprocess
import sys


def test_the_collector_is_back_after_the_start_up_and_frees_cycles() -> None:
    code = (
        "import gc, weakref\n"
        "from mavcontract.process import start_up_begins, start_up_ends\n"
        "start_up_begins()\n"
        "assert not gc.isenabled()\n"
        "import numpy  # what a start-up loads\n"
        "start_up_ends()\n"
        "assert gc.isenabled() and gc.get_freeze_count() > 0\n"
        "class Node:\n"
        "    pass\n"
        "a, b = Node(), Node()\n"
        "a.other, b.other = b, a  # a cycle made in flight\n"
        "gone = weakref.ref(a)\n"
        "del a, b\n"
        "gc.collect()\n"
        "assert gone() is None\n"
        "print('ok')\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert out.stdout.strip() == "ok", out.stderr
