"""Presets: the one home of every number the flight code uses.

Each value is a dataclass field with metadata: unit, allowed range and source
(a table or section of Peng et al. 2025, "Appl. Sci. 15, 11217", or "ours"
with the reason). Code reads values from a :class:`Preset`; nothing else in the
project repeats a constant. A field a ground station may read and set also
carries its MAVLink parameter name (PX4-like, at most 16 characters) and a
one-line description: :data:`PARAMETERS` is generated from them, and is the
parameter list the autopilot serves (PARAM_VALUE index order, wire type),
``autopilot presets`` prints and the ground tools read the names from. Two
presets exist:

- ``paper``: the paper's values read literally. Where the paper's equations
  fix a unit we follow them: its Euler position loop (Sec. 2.2, phi_des =
  m/F (kp e + kd de)) is at acceleration level, its geometric law (Eq. 21-23,
  Lee et al. 2010) uses force and torque gains. Where the paper is silent
  (attitude gains of the Euler law, yaw coefficient, tilt limit) the value is
  ours and says so.
- ``tuned``: our gains. Both laws share one position loop per unit mass
  (omega_n = 2.5 rad/s, damping 0.8), so differences between the laws come
  from their structure (small-angle vs SE(3)), not from unequal tuning.

The frames are NED (world) and FRD (body), SI units throughout.
"""

from __future__ import annotations

import dataclasses
import enum
import struct
from dataclasses import dataclass, field
from typing import Any

from mavcontract.streams import VARIANTS, Variant

__all__ = [
    "MAV_PARAM_TYPE_INT32",
    "MAV_PARAM_TYPE_REAL32",
    "NOISE_PRESETS",
    "PARAMETERS",
    "PARAMETERS_BY_NAME",
    "PRESETS",
    "PRESET_SOURCES",
    "PRESET_NAMES",
    "BatteryParams",
    "EstimatorParams",
    "EulerGains",
    "FailsafeAction",
    "GeometricGains",
    "Home",
    "InitialOffsets",
    "LogParams",
    "MissionParams",
    "ParamSpec",
    "Preset",
    "SafetyParams",
    "SensorParams",
    "SimParams",
    "SupervisorParams",
    "SystemParams",
    "VehicleParams",
    "get_preset",
    "source_of",
    "spec_of",
]

#: the presets, in the order of their SYS_PRESET value
PRESET_NAMES = ("paper", "tuned")


def _spec(
    default: Any, unit: str, lo: float, hi: float, source: str,
    param: str | None = None, text: str = "",
) -> Any:  # fmt: skip
    """A dataclass field carrying its unit, range and source as metadata; ``param`` is
    its MAVLink parameter name (at most 16 characters) if a ground station may read and
    set it, and ``text`` then says what it does (what QGC shows beside the value)."""
    assert param is None or (len(param) <= 16 and text), param
    meta = {"unit": unit, "min": lo, "max": hi, "source": source, "param": param,
            "description": text}  # fmt: skip
    return field(default=default, metadata=meta)


def spec_of(obj: Any, name: str) -> dict[str, Any]:
    """Metadata (unit, min, max, source, param, description) of field ``name`` of a
    params dataclass (``param`` None: not a ground-station parameter)."""
    for f in dataclasses.fields(obj):
        if f.name == name:
            return dict(f.metadata)
    raise KeyError(name)


@dataclass(frozen=True)
class VehicleParams:
    """Rigid body and rotors (paper Table 5, '+' layout of Lee et al. 2010)."""

    mass_kg: float = _spec(3.8, "kg", 0.1, 50.0, "Table 5")
    jx_kgm2: float = _spec(0.082, "kg m^2", 1e-4, 10.0, "Table 5")
    jy_kgm2: float = _spec(0.082, "kg m^2", 1e-4, 10.0, "Table 5")
    jz_kgm2: float = _spec(0.153, "kg m^2", 1e-4, 10.0, "Table 5")
    arm_m: float = _spec(0.3, "m", 0.01, 5.0, "Table 5 (rotor distance l)")
    rotor_max_thrust_n: float = _spec(20.0, "N", 0.1, 500.0, "Table 5: 80 N total / 4 rotors")
    k_f: float = _spec(1.2e-5, "N s^2", 1e-9, 1e-2, "Sec. 3.2: omega_i = sqrt(f_i / k_f)")
    yaw_coeff_m: float = _spec(
        0.016, "m", 1e-4, 0.5, "ours: c = k_M / k_f, not given; 0.016 m is typical"
    )
    motor_tau_s: float = _spec(0.0, "s", 0.0, 1.0, "Sec. 2.1 neglects rotor lag (0 = none)")
    max_rate_rad_s: float = _spec(5.0, "rad/s", 0.1, 50.0, "Table 5 / Sec. 5.3")
    gravity_m_s2: float = _spec(9.8, "m/s^2", 9.0, 10.5, "Sec. 3.1: g = 9.8")

    @property
    def max_total_thrust_n(self) -> float:
        return 4.0 * self.rotor_max_thrust_n

    @property
    def hover_thrust_n(self) -> float:
        return self.mass_kg * self.gravity_m_s2


@dataclass(frozen=True)
class EulerGains:
    """Cascaded PD on Euler angles (Sec. 2.2).

    Position gains act at acceleration level (the paper's phi_des = m/F (kp e + kd de)
    with F ~ m g), attitude gains per unit inertia (M = J (kp e + kd de)).
    """

    # fmt: off
    kp_xy: float = _spec(2.5, "1/s^2", 0.0, 100.0, "Sec. 3.2",
                         "EUL_KP_XY", "Euler law: horizontal position gain")
    kp_z: float = _spec(3.0, "1/s^2", 0.0, 100.0, "Sec. 3.2",
                        "EUL_KP_Z", "Euler law: vertical position gain")
    kd_xy: float = _spec(0.8, "1/s", 0.0, 100.0, "Sec. 3.2",
                         "EUL_KD_XY", "Euler law: horizontal velocity gain")
    kd_z: float = _spec(1.0, "1/s", 0.0, 100.0, "Sec. 3.2",
                        "EUL_KD_Z", "Euler law: vertical velocity gain")
    kp_att: float = _spec(100.0, "1/s^2", 0.0, 2000.0,
                          "ours: not given; omega_n 10 rad/s, like k_R / J_x",
                          "EUL_KP_ATT", "Euler law: roll/pitch angle gain (per inertia)")
    kd_att: float = _spec(20.0, "1/s", 0.0, 200.0, "ours: damping 1.0",
                          "EUL_KD_ATT", "Euler law: roll/pitch rate gain (per inertia)")
    kp_yaw: float = _spec(25.0, "1/s^2", 0.0, 2000.0, "ours: omega_n 5 rad/s",
                          "EUL_KP_YAW", "Euler law: yaw angle gain (per inertia)")
    kd_yaw: float = _spec(10.0, "1/s", 0.0, 200.0, "ours: damping 1.0",
                          "EUL_KD_YAW", "Euler law: yaw rate gain (per inertia)")
    max_tilt_rad: float = _spec(0.785, "rad", 0.05, 1.5, "ours: 45 deg set-point limit",
                                "EUL_TILT_MAX", "Euler law: largest roll/pitch set-point")
    tilt_compensation: bool = _spec(False, "bool", 0, 1,
                                    "Sec. 2.2 uses F = m g + ... (no 1/cos tilt term)",
                                    "EUL_TILT_CMP", "Euler law: 1 divides thrust by cos(tilt)")
    # fmt: on


@dataclass(frozen=True)
class GeometricGains:
    """Lee et al. (2010) SE(3) tracking gains (Sec. 2.3, Eq. 21-23).

    With ``per_unit_mass`` false, k_x [N/m] and k_v [N s/m] are force gains as
    in the printed law; with it true they are multiplied by the mass.
    k_R [N m/rad] and k_omega [N m s/rad] are torque gains in both cases.
    """

    # fmt: off
    kx: float = _spec(5.0, "N/m or 1/s^2", 0.0, 1000.0, "Sec. 3.2",
                      "GEO_KX", "SE(3) law: position gain k_x")
    kv: float = _spec(3.0, "N s/m or 1/s", 0.0, 1000.0, "Sec. 3.2",
                      "GEO_KV", "SE(3) law: velocity gain k_v")
    kr: float = _spec(10.0, "N m/rad", 0.0, 1000.0, "Sec. 3.2",
                      "GEO_KR", "SE(3) law: attitude gain k_R")
    kw: float = _spec(2.0, "N m s/rad", 0.0, 1000.0, "Sec. 3.2",
                      "GEO_KW", "SE(3) law: angular rate gain k_omega")
    per_unit_mass: bool = _spec(False, "bool", 0, 1, "Eq. 21 reads k_x e_x as a force",
                                "GEO_PER_MASS", "SE(3) law: 1 multiplies k_x, k_v by the mass")
    # fmt: on


@dataclass(frozen=True)
class SupervisorParams:
    """Dual-threshold supervisor (Sec. 2.4, 3.1; Eq. 27-41)."""

    # fmt: off
    p_th: float = _spec(0.65, "-", 0.0, 5.0, "Sec. 3.1, Table 6",
                        "SW_P_TH", "switch: proactive index threshold P_th")
    hysteresis: float = _spec(0.8, "-", 0.0, 1.0, "Eq. 41: back when P < 0.8 P_th",
                              "SW_HYST", "switch back when P < SW_HYST * P_th")
    psi_medium: float = _spec(0.4, "-", 0.0, 5.0, "Table 4",
                              "SW_PSI_MED", "attitude index: medium tier from here")
    psi_high: float = _spec(0.6, "-", 0.0, 5.0, "Table 4",
                            "SW_PSI_HIGH", "attitude index: high tier from here")
    decay_lambda: float = _spec(0.1, "1/s", 0.0, 10.0, "Eq. 39",
                                "SW_LAMBDA", "attitude index: decay rate of beta(t)")
    window_n: int = _spec(20, "samples", 1, 1000, "Eq. 37: N_w = 20 (T_w = 0.2 s)",
                          "SW_NW", "jerk index: window length N_w")
    jerk_limit_m_s3: float = _spec(15.0, "m/s^3", 0.1, 1000.0, "Eq. 37: j_lim = 15",
                                   "SW_JLIM", "jerk index: jerk limit j_lim")
    weight_curvature: float = _spec(0.7, "-", 0.0, 1.0, "Eq. 38",
                                    "SW_W_KAPPA", "proactive index: curvature weight")
    weight_jerk: float = _spec(0.3, "-", 0.0, 1.0, "Eq. 38",
                               "SW_W_JERK", "proactive index: jerk weight")
    warning_rearm_s: float = _spec(
        1.0, "s", 0.0, 60.0, "ours: a warning repeats only after its cause was absent this long",
        "SW_REARM", "a warning repeats after its cause was gone this long",
    )
    # fmt: on
    min_speed_m_s: float = _spec(
        1e-3, "m/s", 1e-9, 1.0, "ours: |v_d| floor in kappa_bar = |v x a| / (|v| g)"
    )


@dataclass(frozen=True)
class InitialOffsets:
    """Seeded start-state perturbations (std deviations) of a flight."""

    position_m: float = _spec(0.02, "m", 0.0, 10.0, "ours: small, so seeds differ")
    attitude_rad: float = _spec(0.01, "rad", 0.0, 1.0, "ours")


@dataclass(frozen=True)
class SimParams:
    """Step and integration settings of the in-process simulator."""

    ts_s: float = _spec(0.01, "s", 1e-4, 0.1, "Sec. 3.2: 10 ms step, 100 Hz IMU")
    substeps: int = _spec(1, "-", 1, 100, "ours: RK4 sub-steps per control step")
    diverged_error_m: float = _spec(
        100.0, "m", 1.0, 1e4, "ours: a flight ends as diverged beyond this tracking error"
    )


@dataclass(frozen=True)
class SensorParams:
    """Sensor models of the simulator (noise is per sample, white, unless 'random walk').

    Defaults are realistic MEMS / consumer-GNSS figures (ours, order of
    magnitude of an ICM-42688 IMU with frame vibration, a u-blox M8/M9 GPS,
    a BMP388 barometer). The ``paper`` noise preset replaces the IMU noise by
    the paper's own figures (Sec. 3.1: gyro +-0.3 rad/s; 5 deg attitude error,
    read as accelerometer noise g tan(5 deg) = 0.86 m/s^2).
    """

    imu_rate_hz: float = _spec(100.0, "Hz", 10.0, 2000.0, "Sec. 3.1: 100 Hz IMU")
    accel_noise_m_s2: float = _spec(0.03, "m/s^2", 0.0, 10.0, "ours: MEMS + vibration")
    gyro_noise_rad_s: float = _spec(0.003, "rad/s", 0.0, 5.0, "ours: MEMS + vibration")
    accel_bias_init_m_s2: float = _spec(0.05, "m/s^2", 0.0, 2.0, "ours: turn-on bias, 1 sigma")
    gyro_bias_init_rad_s: float = _spec(0.005, "rad/s", 0.0, 0.5, "ours: turn-on bias, 1 sigma")
    accel_bias_walk: float = _spec(1e-4, "m/s^2/sqrt(s)", 0.0, 0.1, "ours: random walk")
    gyro_bias_walk: float = _spec(1e-5, "rad/s/sqrt(s)", 0.0, 0.01, "ours: random walk")
    gps_rate_hz: float = _spec(10.0, "Hz", 1.0, 50.0, "ours: 5-10 Hz typical")
    gps_pos_noise_m: float = _spec(0.3, "m", 0.0, 50.0, "ours: horizontal, 1 sigma")
    gps_alt_noise_m: float = _spec(0.5, "m", 0.0, 50.0, "ours: vertical, 1 sigma")
    gps_vel_noise_m_s: float = _spec(0.1, "m/s", 0.0, 10.0, "ours: 1 sigma")
    gps_latency_s: float = _spec(0.0, "s", 0.0, 1.0, "ours: 0 = none")
    gps_satellites: int = _spec(12, "-", 0, 64, "ours")
    baro_rate_hz: float = _spec(20.0, "Hz", 1.0, 200.0, "ours")
    baro_noise_m: float = _spec(0.1, "m", 0.0, 10.0, "ours")
    baro_drift_walk: float = _spec(0.002, "m/sqrt(s)", 0.0, 1.0, "ours: random walk")
    mag_rate_hz: float = _spec(20.0, "Hz", 1.0, 200.0, "ours")
    mag_noise_gauss: float = _spec(0.005, "gauss", 0.0, 1.0, "ours: per axis")
    mag_field_n_gauss: float = _spec(0.216, "gauss", -1.0, 1.0, "ours: near PX4 SITL home")
    mag_field_e_gauss: float = _spec(0.006, "gauss", -1.0, 1.0, "ours: near PX4 SITL home")
    mag_field_d_gauss: float = _spec(0.423, "gauss", -1.0, 1.0, "ours: near PX4 SITL home")

    @property
    def mag_field_ned(self) -> tuple[float, float, float]:
        return (self.mag_field_n_gauss, self.mag_field_e_gauss, self.mag_field_d_gauss)


@dataclass(frozen=True)
class EstimatorParams:
    """The error-state EKF's tuning (its noise model is the sensors' own figures)."""

    gate_probability: float = _spec(
        0.999, "-", 0.5, 0.999999, "ours: chi-square innovation gate per update"
    )
    align_s: float = _spec(2.0, "s", 0.1, 60.0, "ours: stationary data for initial alignment")
    init_att_sigma_rad: float = _spec(
        0.002, "rad", 1e-5, 1.0, "ours: floor of the roll/pitch sigma the alignment computes"
    )
    init_yaw_sigma_rad: float = _spec(
        0.002, "rad", 1e-5, 3.2, "ours: floor of the yaw sigma the alignment computes"
    )
    # fmt: off
    unhealthy_ratio: float = _spec(
        1.0, "-", 0.1, 100.0, "ours: innovation test ratio (d^2 / gate) deemed a failure",
        "FS_EKF_RATIO", "innovation test ratio over which the estimator is unhealthy",
    )
    # fmt: on
    converged_att_sigma_rad: float = _spec(
        0.035, "rad", 1e-4, 1.0, "ours: attitude sigma under which the filter is converged"
    )
    gps_reset_s: float = _spec(
        5.0, "s", 0.1, 60.0, "ours, as PX4 EKF2_NOAID_TOUT: GPS rejected this long -> reset to it"
    )
    # a sensor whose reading stays the same this long while the estimate predicts it
    # moves this much is stuck (autopilot.estimation.stuck); each change is far above
    # what the estimate wanders at rest (cm, mrad) and what the HIL fields resolve
    stuck_window_s: float = _spec(
        1.0, "s", 0.1, 60.0, "ours: equal readings this long before a sensor can be stuck"
    )
    stuck_gps_m: float = _spec(1.0, "m", 0.01, 100.0, "ours: predicted GPS position change")
    stuck_baro_m: float = _spec(0.5, "m", 0.01, 100.0, "ours: predicted baro altitude change")
    stuck_mag_gauss: float = _spec(
        0.05, "gauss", 0.001, 1.0, "ours: predicted body field change (about 13 deg of yaw)"
    )


@dataclass(frozen=True)
class BatteryParams:
    """The simulated flight battery and the rotor power that drains it (the vehicle sim's).

    Rotor power is ideal induced power over a figure of merit (momentum theory,
    hover-like inflow): P_i = f_i^1.5 / sqrt(2 rho A) / FM [W] per rotor, plus
    a constant avionics load. With the Table 5 airframe that is ~0.37 kW in
    hover, ~12 minutes on the default pack. Voltage is linear in the charge
    between the empty and full cell voltages (no sag model).
    """

    capacity_wh: float = _spec(74.0, "Wh", 0.01, 2000.0, "ours: 4S 5000 mAh LiPo (14.8 V)")
    cells: int = _spec(4, "-", 1, 14, "ours: 4S")
    cell_full_v: float = _spec(4.2, "V", 3.0, 4.5, "ours: LiPo full")
    cell_empty_v: float = _spec(3.5, "V", 2.5, 4.0, "ours: LiPo empty under load")
    rotor_radius_m: float = _spec(0.19, "m", 0.01, 2.0, "ours: 15-inch propeller")
    air_density_kg_m3: float = _spec(1.225, "kg/m^3", 0.5, 1.5, "ISA sea level")
    figure_of_merit: float = _spec(0.6, "-", 0.2, 1.0, "ours: typical small rotor")
    avionics_w: float = _spec(10.0, "W", 0.0, 500.0, "ours: flight controller, radios, GPS")


class FailsafeAction(enum.IntEnum):
    """What a failsafe does: the value of every ``*_ACT`` and ``GF_ACTION`` parameter.

    Ranked by severity; the codes 1-3 are PX4's NAV_DLL_ACT codes (hold, return,
    land), 0 only warns (PX4: disabled).
    """

    WARN = 0
    HOLD = 1
    RTL = 2
    LAND = 3

    @property
    def label(self) -> str:
        """The word a failsafe STATUSTEXT uses for it."""
        return ("warn", "hold", "return", "land")[self.value]


_ACT = ", ".join(f"{a.value} {a.label}" for a in FailsafeAction)
#: COM_OBL_RC_ACT codes 0-5 (PX4's): their names, and the action each takes here
_OBL_NAMES = ("position (hold)", "altitude (hold)", "stabilized (hold)", "return", "land", "hold")
_OBL_ACTIONS = (FailsafeAction.HOLD, FailsafeAction.HOLD, FailsafeAction.HOLD,
                FailsafeAction.RTL, FailsafeAction.LAND, FailsafeAction.HOLD)  # fmt: skip


@dataclass(frozen=True)
class SystemParams:
    """Which preset's gains and which switching rule fly, and what QGC reads of the airframe."""

    # fmt: off
    preset: int = _spec(0, "-", 0, len(PRESET_NAMES) - 1, "ours", "SYS_PRESET",
                        ", ".join(f"{i} {n}" for i, n in enumerate(PRESET_NAMES))
                        + ": reloads every gain")
    variant: int = _spec(VARIANTS.index(Variant.DUAL), "-", 0, len(VARIANTS) - 1,
                         "ours: the paper's dual-threshold rule by default", "SW_VARIANT",
                         "rule: " + ", ".join(f"{i} {v.value}" for i, v in enumerate(VARIANTS)))
    autostart: int = _spec(0, "-", 0, 0, "PX4 name: the airframe id ground stations read",
                           "SYS_AUTOSTART", "PX4 airframe id QGC reads; fixed 0 (SITL quadrotor)")
    failure_injection: bool = _spec(False, "bool", 0, 1, "PX4 name and default",
                                    "SYS_FAILURE_EN",
                                    "1 allows MAV_CMD_INJECT_FAILURE (in the simulated vehicle)")
    # fmt: on

    @property
    def rule(self) -> Variant:
        """The switching rule ``variant`` names."""
        return VARIANTS[self.variant]


@dataclass(frozen=True)
class MissionParams:
    """Takeoff, missions and landing: the takeoff altitude, the speed of a mission, the
    distance limits every upload (and the pre-arm check) holds a mission to (0 turns a
    limit off), the LAND descent's speeds by height and the brake to rest before
    LAND or RTL, as PX4's."""

    # fmt: off
    takeoff_alt_m: float = _spec(2.5, "m", 0.5, 100.0, "PX4 name and default",
                                 "MIS_TAKEOFF_ALT", "takeoff altitude above home")
    speed_m_s: float = _spec(5.0, "m/s", 0.1, 20.0,
                             "ours: a mission's speed until its first DO_CHANGE_SPEED")
    dist_first_m: float = _spec(900.0, "m", 0.0, 1e5, "PX4 name; ours: 900 m",
                                "MIS_DIST_1WP", "mission: max distance home to first item; 0 off")
    dist_between_m: float = _spec(900.0, "m", 0.0, 1e5, "PX4 name; ours: 900 m",
                                  "MIS_DIST_WPS", "mission: max distance between items; 0 off")
    descent_m_s: float = _spec(1.5, "m/s", 0.5, 4.0, "PX4 name and default", "MPC_Z_V_AUTO_DN",
                               "land: descent speed above MPC_LAND_ALT1")
    land_speed_m_s: float = _spec(0.7, "m/s", 0.3, 3.0, "PX4 name and default", "MPC_LAND_SPEED",
                                  "land: descent speed below MPC_LAND_ALT2, to touchdown")
    land_alt1_m: float = _spec(10.0, "m", 0.0, 122.0, "PX4 name and default", "MPC_LAND_ALT1",
                               "land: height above home where the descent starts to slow")
    land_alt2_m: float = _spec(5.0, "m", 0.0, 122.0, "PX4 name and default", "MPC_LAND_ALT2",
                               "land: height above home from which MPC_LAND_SPEED holds")
    # land and RTL entered in flight first brake to rest (autopilot.flight.brake)
    brake_accel_m_s2: float = _spec(3.0, "m/s^2", 2.0, 15.0, "PX4 name and default",
                                    "MPC_ACC_HOR", "land/RTL: braking deceleration")
    brake_jerk_m_s3: float = _spec(4.0, "m/s^3", 1.0, 80.0, "PX4 name and default",
                                   "MPC_JERK_AUTO", "land/RTL: braking jerk limit")
    # fmt: on


@dataclass(frozen=True)
class SafetyParams:
    """Pre-flight auto-disarm and the failsafes (GCS link, sensor link, estimator,
    geofence, battery, offboard setpoints). Times are sim seconds, so they scale with the lockstep
    speed-up; actions are :class:`FailsafeAction` codes; battery levels are charge
    fractions. The estimator's own limit is ``EstimatorParams.unhealthy_ratio``."""

    # fmt: off
    disarm_preflight_s: float = _spec(
        10.0, "s", 0.0, 300.0, "PX4 name and default",
        "COM_DISARM_PRFLT", "no takeoff this long after arming: disarm; 0 off")
    dl_loss_s: float = _spec(10.0, "s", 1.0, 300.0, "PX4 name and default",
                             "COM_DL_LOSS_T", "GCS heartbeat silence that is a link loss")
    dl_action: FailsafeAction = _spec(
        FailsafeAction.RTL, "-", 0, 3, "PX4 name; ours: return (PX4: off)",
        "NAV_DLL_ACT", f"GCS link loss action (PX4: 0 off): {_ACT}")
    sensor_loss_s: float = _spec(1.0, "s", 0.1, 60.0, "ours", "FS_SENS_LOSS_T",
                                 "no HIL_SENSOR this long: sensor link loss")
    sensor_action: FailsafeAction = _spec(FailsafeAction.LAND, "-", 0, 3, "ours",
                                          "FS_SENS_ACT", f"sensor link loss action: {_ACT}")
    ekf_fail_s: float = _spec(1.0, "s", 0.1, 60.0, "ours", "FS_EKF_T",
                              "innovation ratio over FS_EKF_RATIO this long: failure")
    ekf_action: FailsafeAction = _spec(FailsafeAction.LAND, "-", 0, 3, "ours",
                                       "FS_EKF_ACT", f"estimator failure action: {_ACT}")
    data_loss_s: float = _spec(
        1.0, "s", 0.1, 60.0, "ours: PX4's estimator has its own timeouts",
        "FS_DATA_LOSS_T", "GPS, baro or mag silent this long: lost (GPS lost in flight: land)")
    fence_hor_m: float = _spec(
        1000.0, "m", 0.0, 1e5, "PX4 name; ours: 1 km (PX4: off)",
        "GF_MAX_HOR_DIST", "geofence: horizontal distance from home; 0 off")
    fence_ver_m: float = _spec(
        120.0, "m", 0.0, 1e4, "PX4 name; ours: 120 m (PX4: off)",
        "GF_MAX_VER_DIST", "geofence: altitude above home; 0 off")
    fence_action: FailsafeAction = _spec(
        FailsafeAction.HOLD, "-", 0, 3, "PX4 name; codes ours (as NAV_DLL_ACT)",
        "GF_ACTION", f"geofence breach action: {_ACT}")
    bat_low: float = _spec(0.15, "-", 0.0, 0.5, "PX4 name and default",
                           "BAT_LOW_THR", "battery fraction: warning (and no arming)")
    bat_crit: float = _spec(0.07, "-", 0.0, 0.5, "PX4 name and default",
                            "BAT_CRIT_THR", "battery fraction: COM_LOW_BAT_ACT")
    bat_emergency: float = _spec(0.05, "-", 0.0, 0.5, "PX4 name and default",
                                 "BAT_EMERGEN_THR", "battery fraction: land now")
    bat_crit_action: FailsafeAction = _spec(
        FailsafeAction.RTL, "-", 0, 3, "PX4 name; ours: return",
        "COM_LOW_BAT_ACT", f"action at BAT_CRIT_THR: {_ACT}")
    offboard_loss_s: float = _spec(
        1.0, "s", 0.0, 60.0, "PX4 name, default and range",
        "COM_OF_LOSS_T", "no offboard setpoint this long in OFFBOARD: offboard loss")
    offboard_loss_action: int = _spec(
        0, "-", 0, 5, "PX4 name, codes and default (6 terminate, 7 disarm: not offered)",
        "COM_OBL_RC_ACT", "offboard loss action: " + ", ".join(
            f"{code} {name}" for code, name in enumerate(_OBL_NAMES)))
    # fmt: on

    @property
    def offboard_failsafe(self) -> FailsafeAction:
        """What COM_OBL_RC_ACT does here. Its codes are PX4's; the manual modes it
        names (0 position, 1 altitude, 2 stabilized) need sticks this vehicle has
        none of, so they hold, as PX4 falls back to hold without RC."""
        return _OBL_ACTIONS[int(self.offboard_loss_action)]


@dataclass(frozen=True)
class LogParams:
    """The autopilot's own flight logs (``autopilot.flightlogs``): one per arming, kept in
    the state directory, the oldest removed beyond ``logs_kept`` so the disk never fills."""

    # fmt: off
    logs_kept: int = _spec(20, "-", 1, 500, "ArduPilot name; ours: 20 (ArduPilot: 500)",
                           "LOG_MAX_FILES", "flight logs kept in the state dir; oldest removed")
    # fmt: on


@dataclass(frozen=True)
class Home:
    """Geodetic origin of the local NED frame (the SITL's home)."""

    lat_deg: float = _spec(47.397742, "deg", -90.0, 90.0, "PX4 SITL default home")
    lon_deg: float = _spec(8.545594, "deg", -180.0, 180.0, "PX4 SITL default home")
    alt_m: float = _spec(488.0, "m AMSL", -500.0, 9000.0, "PX4 SITL default home")


@dataclass(frozen=True)
class Preset:
    """Everything a flight needs, under one name.

    ``system``, ``mission``, ``safety`` and ``logs`` are the vehicle's settings rather than
    the preset's: setting SYS_PRESET (:meth:`switched_to`) reloads every other
    group and keeps them.
    """

    name: str
    system: SystemParams
    vehicle: VehicleParams
    euler: EulerGains
    geometric: GeometricGains
    supervisor: SupervisorParams
    sim: SimParams
    offsets: InitialOffsets
    sensors: SensorParams
    estimator: EstimatorParams
    mission: MissionParams
    safety: SafetyParams
    battery: BatteryParams = BatteryParams()
    logs: LogParams = LogParams()

    def switched_to(self, other: Preset) -> Preset:
        """``other``'s gains, thresholds and models with this preset's rule, mission,
        safety and log settings: what setting SYS_PRESET to ``other`` does."""
        system = dataclasses.replace(self.system, preset=other.system.preset)
        return dataclasses.replace(other, system=system, mission=self.mission,
                                   safety=self.safety, logs=self.logs)  # fmt: skip


_PAPER = Preset(
    name="paper",
    system=SystemParams(),
    mission=MissionParams(),
    safety=SafetyParams(),
    vehicle=VehicleParams(),
    euler=EulerGains(),
    geometric=GeometricGains(),
    supervisor=SupervisorParams(),
    sim=SimParams(),
    offsets=InitialOffsets(),
    sensors=SensorParams(),
    estimator=EstimatorParams(),
)

# Tuned: one position loop for both laws, omega_n = 2.5 rad/s and damping 0.8
# per unit mass (kp = omega_n^2, kd = 2 zeta omega_n); Euler gets the 1/cos
# thrust compensation any real cascaded controller has. Attitude gains as paper.
_TUNED_KP = 6.25
_TUNED_KD = 4.0
_TUNED = dataclasses.replace(
    _PAPER,
    name="tuned",
    system=SystemParams(preset=PRESET_NAMES.index("tuned")),
    euler=dataclasses.replace(
        _PAPER.euler,
        kp_xy=_TUNED_KP,
        kp_z=_TUNED_KP,
        kd_xy=_TUNED_KD,
        kd_z=_TUNED_KD,
        tilt_compensation=True,
    ),
    geometric=dataclasses.replace(_PAPER.geometric, kx=_TUNED_KP, kv=_TUNED_KD, per_unit_mass=True),
)

PRESETS: dict[str, Preset] = {p.name: p for p in (_PAPER, _TUNED)}

assert tuple(PRESETS) == PRESET_NAMES and all(
    PRESET_NAMES[p.system.preset] == p.name for p in PRESETS.values()
)

_TUNED_LOOP = "ours (tuned): one position loop per unit mass, omega_n 2.5 rad/s, damping 0.8"
#: the source of a preset's value where it is not the field's own (the metadata's, the
#: paper's reading): "group.field" -> source text; ``source_of`` reads it
PRESET_SOURCES: dict[str, dict[str, str]] = {
    "paper": {},
    "tuned": {
        **{f"euler.{n}": _TUNED_LOOP for n in ("kp_xy", "kp_z", "kd_xy", "kd_z")},
        **{f"geometric.{n}": _TUNED_LOOP for n in ("kx", "kv")},
        "euler.tilt_compensation": "ours (tuned): the 1/cos thrust compensation of a real "
        "cascaded controller",
        "geometric.per_unit_mass": "ours (tuned): gains per unit mass, as the Euler loop's",
        "system.preset": "ours: the index of this preset",
    },
}


def source_of(preset: Preset, group: str, name: str) -> str:
    """Where ``preset``'s value of ``group.name`` comes from: the preset's own reason where
    it departs from the field's declared value, else the field's source."""
    own = PRESET_SOURCES.get(preset.name, {}).get(f"{group}.{name}")
    return own if own is not None else str(spec_of(getattr(preset, group), name)["source"])


#: sensor noise presets: realistic MEMS (default) and the paper's Sec. 3.1 figures
NOISE_PRESETS: dict[str, SensorParams] = {
    "mems": SensorParams(),
    "paper": SensorParams(accel_noise_m_s2=0.86, gyro_noise_rad_s=0.3),
}


def get_preset(name: str) -> Preset:
    """The preset called ``name``; ``KeyError`` names the valid choices."""
    try:
        return PRESETS[name]
    except KeyError:
        raise KeyError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}") from None


# -- the ground-station parameters ---------------------------------------------------
#: MAV_PARAM_TYPE numbers (the MAVLink enum; this module imports no transport)
MAV_PARAM_TYPE_INT32 = 6
MAV_PARAM_TYPE_REAL32 = 9
_TYPE_NAMES = {1: "UINT8", 2: "INT8", 3: "UINT16", 4: "INT16", 5: "UINT32", 6: "INT32",
               7: "UINT64", 8: "INT64", 9: "REAL32", 10: "REAL64"}  # fmt: skip


@dataclass(frozen=True)
class ParamSpec:
    """One parameter a ground station reads and sets, as its preset field declares it.

    On the wire (MAVLink parameter protocol, PARAM_ENCODE_BYTEWISE) an ``integer``
    one (int, bool or :class:`FailsafeAction` field) is MAV_PARAM_TYPE_INT32 with
    its bytes in the float field, as PX4 sends it; the rest are REAL32.
    """

    name: str  # MAVLink param_id, at most 16 characters
    group: str  # the Preset attribute holding it (``supervisor``...)
    field: str  # the field of that group
    integer: bool
    default: float  # the field's declared default (the paper preset's value)
    lo: float
    hi: float
    unit: str
    source: str
    description: str

    @property
    def wire_type(self) -> int:
        """The MAV_PARAM_TYPE it travels as."""
        return MAV_PARAM_TYPE_INT32 if self.integer else MAV_PARAM_TYPE_REAL32

    def encode(self, value: float) -> float:
        """The float field of a PARAM_VALUE carrying ``value`` (integers bytewise)."""
        if self.integer:
            return float(struct.unpack("<f", struct.pack("<i", int(value)))[0])
        return float(value)

    def decode(self, raw: float, param_type: int) -> float:
        """The value a PARAM_SET or PARAM_VALUE of type ``param_type`` carries.

        Raises ValueError if that is not this parameter's type (PX4 refuses such a set).
        """
        if param_type != self.wire_type:
            sent = _TYPE_NAMES.get(param_type, f"type {param_type}")
            raise ValueError(f"{self.name} is {_TYPE_NAMES[self.wire_type]}, sent as {sent}")
        if self.integer:
            return float(struct.unpack("<i", struct.pack("<f", raw))[0])
        return float(raw)


def _declared() -> tuple[ParamSpec, ...]:
    """Every field with a MAVLink name, in Preset group order, then field order."""
    out = []
    for g in dataclasses.fields(Preset):
        group = getattr(_PAPER, g.name)
        if not dataclasses.is_dataclass(group):
            continue
        for f in dataclasses.fields(group):
            m, default = f.metadata, f.default
            if m["param"] is not None:
                assert isinstance(default, (int, float)), f.name
                out.append(ParamSpec(
                    m["param"], g.name, f.name, isinstance(default, int), float(default),
                    float(m["min"]), float(m["max"]), m["unit"], m["source"], m["description"],
                ))  # fmt: skip
    return tuple(out)


#: every ground-station parameter, in PARAM_VALUE index order
PARAMETERS: tuple[ParamSpec, ...] = _declared()
PARAMETERS_BY_NAME: dict[str, ParamSpec] = {p.name: p for p in PARAMETERS}
assert len(PARAMETERS_BY_NAME) == len(PARAMETERS), "a MAVLink name declared twice"
