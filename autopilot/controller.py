"""The flight controller core: supervisor + both laws + mixer, one step at a time.

This is the piece the in-process simulator and the SITL autopilot process
share. It takes a state (truth or estimate) and the reference of the step and
returns rotor thrusts; no I/O, no clocks.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import NamedTuple, Protocol

import numpy as np

from autopilot.control.euler import EulerPD
from autopilot.control.geometric import GeometricSE3
from autopilot.control.mixer import Mixer
from autopilot.control.types import Command, Reference, State
from autopilot.supervisor import Law, Supervisor, SupervisorOutput, Tier, Variant
from mavcontract.presets import Preset

__all__ = ["LAWS", "ControlLaw", "FlightController", "StepResult"]


class ControlLaw(Protocol):
    """What every law provides (see :class:`EulerPD`, :class:`GeometricSE3`)."""

    name: str

    def reset(self) -> None: ...

    def update(self, t: float, state: State, ref: Reference) -> Command: ...


@dataclass(frozen=True)
class LawEntry:
    """A registered law: how to build it from a preset, and its name."""

    factory: Callable[[Preset], ControlLaw]
    name: str


LAWS: Mapping[Law, LawEntry] = {
    Law.EULER: LawEntry(lambda p: EulerPD(p.euler, p.vehicle), "euler"),
    Law.GEOMETRIC: LawEntry(lambda p: GeometricSE3(p.geometric, p.vehicle), "geometric"),
}


class StepResult(NamedTuple):
    """One controller step: rotor thrusts [N] (4,), the law's command, the supervisor's view."""

    rotor_thrusts_n: np.ndarray
    command: Command
    supervision: SupervisorOutput


class FlightController:
    """Supervisor-switched control: Euler PD in gentle flight, SE(3) when both indices agree.

    Parameters
    ----------
    preset : Preset
    variant : Variant
        Switching rule, or a fixed law.
    """

    def __init__(self, preset: Preset, variant: Variant) -> None:
        self.preset = preset
        self.variant = variant
        self.laws = {law: entry.factory(preset) for law, entry in LAWS.items()}
        self.mixer = Mixer(preset.vehicle)
        self.supervisor = Supervisor(
            preset.supervisor, variant, preset.sim.ts_s, preset.vehicle.gravity_m_s2
        )
        self._last = SupervisorOutput(self.supervisor.law, 0.0, 0.0, Tier.LOW, ())

    def retune(self, preset: Preset, variant: Variant) -> None:
        """Apply new parameters from the next step on (the laws are stateless; the
        supervisor keeps the law in charge and its history)."""
        self.preset, self.variant = preset, variant
        self.laws = {law: entry.factory(preset) for law, entry in LAWS.items()}
        self.mixer = Mixer(preset.vehicle)
        self.supervisor.retune(preset.supervisor, variant)

    def reset(self, t0: float = 0.0) -> None:
        """Start a new flight at ``t0`` [s]."""
        self.supervisor.reset(t0)
        for law in self.laws.values():
            law.reset()

    def step(
        self, t: float, state: State, ref: Reference, measured: Reference | None = None
    ) -> StepResult:
        """Rotor thrusts for this step at time ``t`` [s].

        ``measured`` is the reference as the supervisor measures it (default
        ``ref``): the paper's Table 9 corrupts what the proactive layer sees with
        trajectory measurement noise while the laws track the clean reference.

        Raises
        ------
        ValueError
            If the state or reference holds NaN or inf (the supervisor checks
            first): nothing non-finite reaches a law or the supervisor's
            history; the caller holds its last command or fails safe.
        """
        before = self.supervisor.law
        out = self.supervisor.step(t, state, ref if measured is None else measured)
        if out.events:
            if any(e.kind == "warning" for e in out.events):
                self.laws[Law.GEOMETRIC].reset()  # prepare it (Table 4, medium tier)
            if out.law is not before:
                self.laws[out.law].reset()
        cmd = self.laws[out.law].update(t, state, ref)
        self._last = out
        return StepResult(self.mixer.mix(cmd), cmd, out)

    def step_fixed(self, t: float, state: State, ref: Reference, law: Law) -> StepResult:
        """One step of ``law`` alone: the supervisor is not advanced (a hold)."""
        if not np.isfinite(state.vector).all() or not np.isfinite(ref.vector).all():
            raise ValueError("non-finite state or reference given to the flight controller")
        cmd = self.laws[law].update(t, state, ref)
        out = SupervisorOutput(law, self._last.p, self._last.psi, self._last.tier, ())
        return StepResult(self.mixer.mix(cmd), cmd, out)
