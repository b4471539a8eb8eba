"""The flight controller core: supervisor + both laws + mixer, one step at a time.

This is the piece the in-process simulator and the SITL autopilot process
share. It takes a state (truth or estimate) and the reference of the step and
returns rotor thrusts; no I/O, no clocks.

Either side of the switched pair may be a law of the user's
(:mod:`autopilot.control.custom`). Such a law is guarded: if its ``update`` or
``reset`` raises, or it returns something that is not a finite
``Command`` (thrust >= 0, moment of shape (3,)), the built-in Euler law flies
that step and the rest of the flight (no more switching), and a ``law_fault``
event says why.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from time import perf_counter_ns
from types import MappingProxyType
from typing import NamedTuple, Protocol

import numpy as np
from numba import njit

from autopilot.control.custom import check_command, load_law_class
from autopilot.control.euler import EulerPD, euler_pd_step
from autopilot.control.geometric import GeometricSE3, geometric_step
from autopilot.control.mixer import Mixer, mix
from autopilot.control.types import Command, Reference, State
from autopilot.cputime import charge, charge_since, now_ns
from autopilot.supervisor import Event, Law, Supervisor, SupervisorOutput, Tier, Variant
from mavcontract.presets import Preset

__all__ = ["LAWS", "ControlLaw", "FlightController", "StepResult", "law_and_mix_timed"]

#: a NamedTuple built without its Python-level ``__new__`` (the same tuple, cheaper)
_new = tuple.__new__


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


_EULER = Law.EULER

#: the built-in laws' codes in :func:`_law_and_mix`
_FUSED: Mapping[type, int] = {EulerPD: 0, GeometricSE3: 1}


@njit(cache=True)
def _law_and_mix(
    code: int, s: np.ndarray, r: np.ndarray, k: np.ndarray, d: float, c: float, f_max: float,
    moment: np.ndarray, rotors: np.ndarray,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """A built-in law's step and the mixer in one call: ``code`` 0 the Euler law
    (:func:`euler_pd_step`), 1 the geometric law (:func:`geometric_step`), on a State
    vector ``s`` (13,) and Reference vector ``r`` (14,) with the law's ``k``; returns
    the thrust [N], writes the moment FRD [N m] to ``moment`` (3,) and the rotor
    thrusts [N] to ``rotors`` (4,) (:func:`mix` with the mixer's arm ``d`` [m], yaw
    coefficient ``c`` [m] and ``f_max`` [N]): the numbers of ``law.update`` then
    ``Mixer.mix``, to the bit."""
    cmd = np.empty(4)
    if code == 0:
        euler_pd_step(s, r, k, cmd)
    else:
        geometric_step(s, r, k, cmd)
    mix(cmd[0], cmd[1:4], d, c, f_max, rotors)
    moment[0], moment[1], moment[2] = cmd[1], cmd[2], cmd[3]
    return cmd[0]


@njit(cache=True)
def law_and_mix_timed(
    meter: np.ndarray, code: int, s: np.ndarray, r: np.ndarray, k: np.ndarray, d: float,
    c: float, f_max: float, moment: np.ndarray, rotors: np.ndarray,
) -> float:  # pragma: no cover - compiled  # fmt: skip
    """:func:`_law_and_mix`, its duration added to ``meter`` (``autopilot.cputime``)."""
    t0 = now_ns(meter)
    thrust = _law_and_mix(code, s, r, k, d, c, f_max, moment, rotors)
    charge(meter, t0)
    return thrust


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
    custom : mapping Law -> str, optional
        Sides flown by a user's law instead of the built-in one: the slot and
        its ``package.module:Class`` or entry point name (``LawChoice.custom``).

    Raises
    ------
    LawSpecError
        If a custom law cannot be imported; any exception of its constructor
        passes through (the command lines turn both into one line, exit 2).
    """

    def __init__(
        self, preset: Preset, variant: Variant, custom: Mapping[Law, str] | None = None
    ) -> None:
        self.preset = preset
        self.variant = variant
        self._specs = dict(custom or {})
        self._classes = {law: load_law_class(spec) for law, spec in self._specs.items()}
        #: the first fault of a custom law (a ``law_fault`` event), None while all is well
        self.fault: Event | None = None
        self.laws = self._build(preset)
        self.mixer = Mixer(preset.vehicle)
        self.supervisor = Supervisor(
            preset.supervisor, variant, preset.sim.ts_s, preset.vehicle.gravity_m_s2
        )
        #: CPU of the compiled controller work, the supervisor's included (autopilot.cputime)
        self.meter = self.supervisor.meter
        self._last = SupervisorOutput(self.supervisor.law, 0.0, 0.0, Tier.LOW, ())
        self._t = 0.0  # time [s] of the last step
        self._unsaid: Event | None = None  # a fault the next step's output must carry

    @property
    def laws(self) -> Mapping[Law, ControlLaw]:
        """The law object of each side (read-only: assign a whole new mapping, which
        the step's own pair of laws follows)."""
        return MappingProxyType(self._laws)

    @laws.setter
    def laws(self, built: Mapping[Law, ControlLaw]) -> None:
        self._laws = dict(built)
        # the step picks its side by identity (an Enum key hashes in Python, every step)
        self._pair = (built[Law.EULER], built[Law.GEOMETRIC])

    def _build(self, preset: Preset) -> dict[Law, ControlLaw]:
        built = {law: entry.factory(preset) for law, entry in LAWS.items()}
        if self.fault is None:
            built.update({law: cls(preset) for law, cls in self._classes.items()})
        return built

    @property
    def guarded(self) -> bool:
        """A custom law is flying one side (and has not faulted)."""
        return bool(self._classes) and self.fault is None

    def retune(self, preset: Preset, variant: Variant) -> None:
        """Apply new parameters from the next step on (the laws are stateless; the
        supervisor keeps the law in charge and its history). After a law fault the
        built-in Euler law keeps flying alone."""
        self.preset = preset
        self.variant = variant if self.fault is None else Variant.EULER
        try:
            self.laws = self._build(preset)
        except Exception as exc:  # noqa: BLE001 - a custom constructor
            self._fall_back(self._t, f"constructor: {_why(exc)}")
        self.mixer = Mixer(preset.vehicle)
        self.supervisor.retune(preset.supervisor, self.variant)

    def reset(self, t0: float = 0.0) -> None:
        """Start a new flight at ``t0`` [s]."""
        self.supervisor.reset(t0)
        for law in list(self.laws):
            self._reset(t0, law)

    def _reset(self, t: float, law: Law) -> None:
        if not self.guarded or law not in self._classes:
            self.laws[law].reset()
            return
        try:
            self.laws[law].reset()
        except Exception as exc:  # noqa: BLE001 - user code
            self._fall_back(t, f"{self._specs[law]} reset(): {_why(exc)}")

    def _update(self, t: float, state: State, ref: Reference, law: Law) -> Command:
        """``law``'s command; a custom law is checked, and on a fault Euler answers."""
        self._t = t
        if not self.guarded or law not in self._classes:
            return self.laws[law].update(t, state, ref)
        try:
            return check_command(self.laws[law].update(t, state, ref))
        except Exception as exc:  # noqa: BLE001 - user code: any failure falls back
            self._fall_back(t, f"{self._specs[law]} update(): {_why(exc)}")
        return self.laws[Law.EULER].update(t, state, ref)

    def _fall_back(self, t: float, reason: str) -> None:
        """From now on the built-in laws, Euler in charge, no switching."""
        last = self._last
        self.fault = Event(t, "law_fault", last.p, last.psi, last.tier, Law.EULER, reason)
        self.laws = self._build(self.preset)
        self.laws[Law.EULER].reset()
        self.variant = Variant.EULER
        self.supervisor.law = Law.EULER
        self.supervisor.retune(self.supervisor.prm, Variant.EULER)
        self.supervisor.events.append(self.fault)
        self._unsaid = self.fault

    def _say_fault(self, out: SupervisorOutput) -> SupervisorOutput:
        """``out`` with a new fault among its events, Euler in charge (once per fault)."""
        if self._unsaid is None:
            return out
        fault, self._unsaid = self._unsaid, None
        return SupervisorOutput(Law.EULER, out.p, out.psi, out.tier, (*out.events, fault))

    def step(
        self, t: float, state: State, ref: Reference, measured: Reference | None = None,
        p: float | None = None,
    ) -> StepResult:  # fmt: skip
        """Rotor thrusts for this step at time ``t`` [s].

        ``measured`` is the reference as the supervisor measures it (default
        ``ref``): the paper's Table 9 corrupts what the proactive layer sees with
        trajectory measurement noise while the laws track the clean reference.
        ``p``, if given, is this step's proactive index, estimated elsewhere (OFFBOARD:
        from the setpoints' history), and the reference history is not advanced.

        Raises
        ------
        ValueError
            If the state or reference holds NaN or inf (the supervisor checks
            first): nothing non-finite reaches a law or the supervisor's
            history; the caller holds its last command or fails safe.
        """
        before = self.supervisor.law
        if p is not None:
            out = self.supervisor.step_given_p(t, state, ref, p)
        else:
            sup = self.supervisor  # sup.step(t, state, measured or ref), inlined
            p_now, psi = sup.indices(t, state, ref if measured is None else measured)
            out = sup.decide(t, p_now, psi)
        self._last = out
        if out.events:
            if any(e.kind == "warning" for e in out.events):
                self._reset(t, Law.GEOMETRIC)  # prepare it (Table 4, medium tier)
            if out.law is not before:
                self._reset(t, out.law)
        if self._classes:
            t0 = perf_counter_ns()  # a law in Python: its time is its call's (the meter's)
            cmd = self._update(t, state, ref, self.supervisor.law)
            rotors = self.mixer.mix(cmd)
            charge_since(self.meter, t0)
            out = self._last = self._say_fault(out)
            return _new(StepResult, (rotors, cmd, out))
        # built-in laws only: _update's and _say_fault's plain case, inlined
        self._t = t
        law = self._in_charge()
        code = _FUSED.get(type(law))
        if code is not None:  # law.update and self.mixer.mix in one compiled call
            moment, rotors = np.empty(3), np.empty(4)
            d, c, f_max = self.mixer.figures
            thrust = law_and_mix_timed(self.meter, code, state.vector, ref.vector,
                                       law.gains, d, c, f_max, moment, rotors)  # type: ignore[attr-defined]  # fmt: skip
            cmd = _new(Command, (thrust, moment, law.name))
            return _new(StepResult, (rotors, cmd, out))
        t0 = perf_counter_ns()
        cmd = law.update(t, state, ref)
        rotors = self.mixer.mix(cmd)
        charge_since(self.meter, t0)
        return _new(StepResult, (rotors, cmd, out))  # StepResult(...), every step

    def hand_over(self) -> tuple[int, np.ndarray, float, float, float] | None:
        """What a compiled caller (``sim.stretch``) needs to run :meth:`step`'s built-in
        case itself: the law in charge's :func:`_law_and_mix` code, its gains (the array
        itself: read only) and the mixer's figures; None where :meth:`step` would not
        take that case (custom law classes, or a law with no compiled code)."""
        if self._classes or not all(type(law) in _FUSED for law in self._pair):
            return None
        law = self._in_charge()
        return (_FUSED[type(law)], law.gains, *self.mixer.figures)  # type: ignore[attr-defined]

    def law_name(self) -> str:
        """The name of the law in charge (its commands' ``law``)."""
        return self._in_charge().name

    def _in_charge(self) -> ControlLaw:
        """The built-in law the supervisor has in charge."""
        return self._pair[0] if self.supervisor.law is _EULER else self._pair[1]

    def take_back(self, t: float, out: SupervisorOutput) -> None:
        """Book a step at ``t`` [s] that a compiled caller ran as :meth:`step` would (from
        :meth:`hand_over`), its supervisor output ``out``."""
        self._t = t
        self._last = out

    def step_fixed(self, t: float, state: State, ref: Reference, law: Law) -> StepResult:
        """One step of ``law`` alone: the supervisor is not advanced (a hold)."""
        if not np.isfinite(state.vector).all() or not np.isfinite(ref.vector).all():
            raise ValueError("non-finite state or reference given to the flight controller")
        if self.fault is not None:
            law = Law.EULER
        t0 = perf_counter_ns()
        cmd = self._update(t, state, ref, law)
        rotors = self.mixer.mix(cmd)
        charge_since(self.meter, t0)
        out = SupervisorOutput(law, self._last.p, self._last.psi, self._last.tier, ())
        out = self._say_fault(out)
        return StepResult(rotors, cmd, out)


def _why(exc: BaseException) -> str:
    """One line: the exception's type and message."""
    text = str(exc).splitlines()[0] if str(exc) else ""
    return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
