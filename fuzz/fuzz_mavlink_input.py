"""atheris (libFuzzer) fuzzing of the autopilot's ground-station MAVLink input.

Each input is turned into datagrams for a real GcsLink (``tests/fuzz_harness.py``):
the first byte picks how (raw bytes; a valid frame of any message type with
field values from the input; that frame truncated or with one byte changed;
a mission upload), the rest supplies the bytes and values. After each input
the link must not have raised an unexpected exception, must answer a
PARAM_REQUEST_READ, and any mission it holds must be flyable. A failure
raises, so libFuzzer stops and writes the crashing input.

    pip install atheris            # wheels for CPython 3.11 on Linux x86-64
    python fuzz/fuzz_mavlink_input.py -runs=20000        # libFuzzer options follow
    python fuzz/fuzz_mavlink_input.py -max_total_time=300 corpus/
"""

from __future__ import annotations

import math
import struct
import sys
from pathlib import Path
from typing import Any

import atheris

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests"))

# numba-compiled kernels must not be instrumented (numba cannot type atheris' hooks):
# load them first, then instrument the link, mission and parameter code as it is imported
import autopilot.control.rotation  # noqa: E402, F401
import autopilot.core  # noqa: E402, F401

with atheris.instrument_imports(include=["autopilot", "fuzz_harness", "pymavlink"]):
    from fuzz_harness import INBOUND, Harness, M, accepted_mission_is_valid

    from autopilot.node import mission_steps
    from mavcontract.presets import Home

TYPES = sorted(M.mavlink_map.values(), key=lambda c: c.id)
OURS = [getattr(M, f"MAVLink_{n.lower()}_message") for n in INBOUND]
INT_FORMATS = {"uint8_t": "B", "int8_t": "b", "uint16_t": "H", "int16_t": "h",
               "uint32_t": "I", "int32_t": "i", "uint64_t": "Q", "int64_t": "q"}  # fmt: skip
EXPECTED_ERRORS = {"ValueError"}

harness: Harness | None = None
inputs = 0


def _one(fdp: atheris.FuzzedDataProvider, ftype: str) -> Any:
    if ftype == "float":
        return struct.unpack("<f", fdp.ConsumeBytes(4).ljust(4, b"\0"))[0]  # NaN, inf included
    if ftype == "double":
        return fdp.ConsumeRegularFloat() if fdp.ConsumeBool() else fdp.ConsumeProbability() * 1e300
    fmt = INT_FORMATS[ftype]
    size = struct.calcsize(fmt)
    return struct.unpack("<" + fmt, fdp.ConsumeBytes(size).ljust(size, b"\0"))[0]


def _message(fdp: atheris.FuzzedDataProvider) -> Any:
    pool = OURS if fdp.ConsumeBool() else TYPES
    cls = pool[fdp.ConsumeIntInRange(0, len(pool) - 1)]
    values = []
    for field, ftype in zip(cls.fieldnames, cls.fieldtypes, strict=True):
        n = cls.array_lengths[cls.ordered_fieldnames.index(field)]
        if ftype == "char":
            values.append(fdp.ConsumeBytes(fdp.ConsumeIntInRange(0, max(1, n))))
        elif n:
            values.append([_one(fdp, ftype) for _ in range(n)])
        else:
            values.append(_one(fdp, ftype))
    return cls(*values)


def _datagrams(h: Harness, data: bytes) -> list[bytes]:
    fdp = atheris.FuzzedDataProvider(data)
    how = fdp.ConsumeIntInRange(0, 3)
    if how == 0:
        return [data]
    frames = [h.pack(_message(fdp)) for _ in range(fdp.ConsumeIntInRange(1, 4))]
    if how == 2:
        out = []
        for f in frames:
            cut, where = fdp.ConsumeIntInRange(0, len(f)), fdp.ConsumeIntInRange(0, len(f) - 1)
            out.append(f[:cut])
            out.append(
                f[:where] + bytes([f[where] ^ fdp.ConsumeIntInRange(1, 255)]) + f[where + 1 :]
            )
        return out
    if how == 3:  # a whole upload: the count, then the items
        count = fdp.ConsumeIntInRange(0, 6)
        out = [h.pack(M.MAVLink_mission_count_message(1, 1, count, 0))]
        for seq in range(count):
            p = [_one(fdp, "float") for _ in range(5)]
            out.append(
                h.pack(
                    M.MAVLink_mission_item_int_message(
                        1,
                        1,
                        seq,
                        fdp.ConsumeIntInRange(0, 12),
                        fdp.ConsumeIntInRange(0, 200),
                        int(seq == 0),
                        1,
                        *p[0:4],
                        _one(fdp, "int32_t"),
                        _one(fdp, "int32_t"),
                        p[4],
                        0,
                    )
                )
            )
        return out
    return frames


def test_one_input(data: bytes) -> None:
    global harness
    if harness is None:
        harness = Harness()
    h = harness
    h.feed(_datagrams(h, data))
    global inputs
    inputs += 1
    if inputs % 10000 == 0:
        _summary()
    if not set(h.link.errors) <= EXPECTED_ERRORS:
        raise RuntimeError(f"the link raised {h.link.errors}")
    if not h.still_answers():
        raise RuntimeError("the link stopped answering")
    problem = accepted_mission_is_valid(h.link.missions.items)
    if problem:
        raise RuntimeError(f"an invalid mission was accepted: {problem}")
    for step in mission_steps(h.link.missions.items, Home()):
        if step.point is not None and not all(math.isfinite(c) for c in step.point):
            raise RuntimeError(f"mission step not finite: {step}")


def _summary() -> None:
    if harness is not None:  # every 10000 inputs (libFuzzer ends with _exit: no atexit runs)
        print(f"fuzz: {harness.frames} datagrams sent, {harness.link.rejected} refused "
              f"{harness.link.errors}, {harness.link.missions.version} missions accepted "
              "or cleared", flush=True)  # fmt: skip


def main() -> None:
    atheris.Setup(sys.argv, test_one_input)
    atheris.Fuzz()


if __name__ == "__main__":
    main()
