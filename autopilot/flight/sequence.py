"""The order a mission's items are flown in: DO_JUMP followed, its repeat count kept.

A mission has no conditional item, so the order is known at upload:
:func:`flight_order` unrolls it into the list of item indices the vehicle
visits, as PX4's navigator walks it (``MissionBase::getNonJumpItem``):

- a DO_JUMP (param1 target seq, param2 repeat count) sends the vehicle to
  its target while it has been taken fewer times than its repeat count, so
  ``repeat = 2`` flies the items between target and jump 3 times; after that
  it is passed over (its counter is kept for the rest of the flight);
- a start on a DO_JUMP (MISSION_SET_CURRENT onto it) follows the jump to its
  target without counting a repetition (PX4 resolves a current item that is
  a DO_JUMP the same way), see :func:`resolve`;
- DO_JUMP items never appear in the order: they are control flow, not items.

The order is bounded (``MAX_ORDER`` items, a loop of jumps that never ends
raises): a mission whose order is longer is refused at upload.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import NamedTuple

__all__ = ["MAX_ORDER", "DO_JUMP", "Jump", "OrderError", "flight_order", "resolve"]

DO_JUMP = 177
#: the most item visits one mission may unroll into (10 x the largest mission)
MAX_ORDER = 20_000


class Jump(NamedTuple):
    """A DO_JUMP: the seq it jumps to and how many times it repeats."""

    target: int
    repeat: int


class OrderError(ValueError):
    """A mission whose order cannot be unrolled (too long, or a jump to a jump forever)."""


def resolve(jumps: Sequence[Jump | None], seq: int) -> int:
    """The item a start on ``seq`` flies first: a DO_JUMP is followed to its target
    (chains too) without counting; -1 if the chain never leaves the jumps."""
    seen = set()
    while 0 <= seq < len(jumps) and jumps[seq] is not None:
        if seq in seen:
            return -1
        seen.add(seq)
        seq = jumps[seq].target  # type: ignore[union-attr]
    return seq


def flight_order(jumps: Sequence[Jump | None], start: int = 0) -> list[int]:
    """Indices of the items flown from ``start`` on, in order (``jumps[i]`` is the
    DO_JUMP at index i, None for any other item). OrderError past ``MAX_ORDER``."""
    n = len(jumps)
    taken = [0] * n
    order: list[int] = []
    i = resolve(jumps, start)
    steps = 0
    while 0 <= i < n:
        steps += 1
        if len(order) > MAX_ORDER or steps > 4 * MAX_ORDER:
            raise OrderError(f"the jumps unroll past {MAX_ORDER} items")
        jump = jumps[i]
        if jump is None:
            order.append(i)
            i += 1
        elif taken[i] < jump.repeat:
            taken[i] += 1
            i = jump.target
        else:
            i += 1
    return order
