"""Laws of a user's own for the tests: well-behaved ones and ones that break the contract.

The faulty ones fly the built-in Euler law until ``FAULT_T`` [s], then misbehave
in one way each, so a test sees the fault happen in flight.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from autopilot.control.euler import EulerPD
from autopilot.control.geometric import GeometricSE3
from autopilot.control.types import Command, Reference, State
from mavcontract.presets import Preset

FAULT_T = 1.0


class CountingGeometric:
    """The built-in geometric law, counting its steps (class-wide: the test reads it)."""

    name = "counting_geometric"
    updates = 0

    def __init__(self, preset: Preset) -> None:
        self._law = GeometricSE3(preset.geometric, preset.vehicle)

    def reset(self) -> None:
        self._law.reset()

    def update(self, t: float, state: State, ref: Reference) -> Command:
        CountingGeometric.updates += 1
        return self._law.update(t, state, ref)


class _EulerUntilFault:
    name = "faulty"

    def __init__(self, preset: Preset) -> None:
        self._law = EulerPD(preset.euler, preset.vehicle)

    def reset(self) -> None:
        pass

    def update(self, t: float, state: State, ref: Reference) -> Command:
        cmd = self._law.update(t, state, ref)
        return cmd if t < FAULT_T else self.fault(cmd)

    def fault(self, cmd: Command) -> Any:
        raise NotImplementedError


class Raises(_EulerUntilFault):
    def fault(self, cmd: Command) -> Any:
        raise RuntimeError("my law broke")


class ReturnsNan(_EulerUntilFault):
    def fault(self, cmd: Command) -> Any:
        return Command(math.nan, cmd.moment_nm, self.name)


class WrongShape(_EulerUntilFault):
    def fault(self, cmd: Command) -> Any:
        return Command(cmd.thrust_n, np.zeros(2), self.name)


class NotACommand(_EulerUntilFault):
    def fault(self, cmd: Command) -> Any:
        return cmd.thrust_n


class ResetRaises(_EulerUntilFault):
    def reset(self) -> None:
        raise ValueError("cannot reset")


class BadInit:
    def __init__(self, preset: Preset) -> None:
        raise RuntimeError("needs a licence file")

    def reset(self) -> None: ...

    def update(self, t: float, state: State, ref: Reference) -> Command:
        raise AssertionError("never built")


class NoUpdate:
    def reset(self) -> None: ...
