"""Presets: the one home of every number the flight code uses.

Each value is a dataclass field with metadata: unit, allowed range and source
(a table or section of Peng et al. 2025, "Appl. Sci. 15, 11217", or "ours"
with the reason). Code reads values from a :class:`Preset`; nothing else in the
project repeats a constant. Two presets exist:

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
from dataclasses import dataclass, field
from typing import Any

__all__ = [
    "PRESETS",
    "NOISE_PRESETS",
    "BatteryParams",
    "EstimatorParams",
    "EulerGains",
    "GeometricGains",
    "Home",
    "InitialOffsets",
    "Preset",
    "SensorParams",
    "SimParams",
    "SupervisorParams",
    "VehicleParams",
    "get_preset",
    "spec_of",
]


def _spec(default: Any, unit: str, lo: float, hi: float, source: str) -> Any:
    """A dataclass field carrying its unit, range and source as metadata."""
    return field(default=default, metadata={"unit": unit, "min": lo, "max": hi, "source": source})


def spec_of(obj: Any, name: str) -> dict[str, Any]:
    """Metadata (unit, min, max, source) of field ``name`` of a params dataclass."""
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

    kp_xy: float = _spec(2.5, "1/s^2", 0.0, 100.0, "Sec. 3.2")
    kp_z: float = _spec(3.0, "1/s^2", 0.0, 100.0, "Sec. 3.2")
    kd_xy: float = _spec(0.8, "1/s", 0.0, 100.0, "Sec. 3.2")
    kd_z: float = _spec(1.0, "1/s", 0.0, 100.0, "Sec. 3.2")
    kp_att: float = _spec(
        100.0, "1/s^2", 0.0, 2000.0, "ours: not given; omega_n 10 rad/s, like k_R / J_x"
    )
    kd_att: float = _spec(20.0, "1/s", 0.0, 200.0, "ours: damping 1.0")
    kp_yaw: float = _spec(25.0, "1/s^2", 0.0, 2000.0, "ours: omega_n 5 rad/s")
    kd_yaw: float = _spec(10.0, "1/s", 0.0, 200.0, "ours: damping 1.0")
    max_tilt_rad: float = _spec(0.785, "rad", 0.05, 1.5, "ours: 45 deg set-point limit")
    tilt_compensation: bool = _spec(
        False, "bool", 0, 1, "Sec. 2.2 uses F = m g + ... (no 1/cos tilt term)"
    )


@dataclass(frozen=True)
class GeometricGains:
    """Lee et al. (2010) SE(3) tracking gains (Sec. 2.3, Eq. 21-23).

    With ``per_unit_mass`` false, k_x [N/m] and k_v [N s/m] are force gains as
    in the printed law; with it true they are multiplied by the mass.
    k_R [N m/rad] and k_omega [N m s/rad] are torque gains in both cases.
    """

    kx: float = _spec(5.0, "N/m or 1/s^2", 0.0, 1000.0, "Sec. 3.2")
    kv: float = _spec(3.0, "N s/m or 1/s", 0.0, 1000.0, "Sec. 3.2")
    kr: float = _spec(10.0, "N m/rad", 0.0, 1000.0, "Sec. 3.2")
    kw: float = _spec(2.0, "N m s/rad", 0.0, 1000.0, "Sec. 3.2")
    per_unit_mass: bool = _spec(False, "bool", 0, 1, "Eq. 21 reads k_x e_x as a force")


@dataclass(frozen=True)
class SupervisorParams:
    """Dual-threshold supervisor (Sec. 2.4, 3.1; Eq. 27-41)."""

    p_th: float = _spec(0.65, "-", 0.0, 5.0, "Sec. 3.1, Table 6")
    hysteresis: float = _spec(0.8, "-", 0.0, 1.0, "Eq. 41: back when P < 0.8 P_th")
    psi_medium: float = _spec(0.4, "-", 0.0, 5.0, "Table 4")
    psi_high: float = _spec(0.6, "-", 0.0, 5.0, "Table 4")
    decay_lambda: float = _spec(0.1, "1/s", 0.0, 10.0, "Eq. 39")
    window_n: int = _spec(20, "samples", 1, 1000, "Eq. 37: N_w = 20 (T_w = 0.2 s)")
    jerk_limit_m_s3: float = _spec(15.0, "m/s^3", 0.1, 1000.0, "Eq. 37: j_lim = 15")
    weight_curvature: float = _spec(0.7, "-", 0.0, 1.0, "Eq. 38")
    weight_jerk: float = _spec(0.3, "-", 0.0, 1.0, "Eq. 38")
    warning_rearm_s: float = _spec(
        1.0, "s", 0.0, 60.0, "ours: a warning repeats only after its cause was absent this long"
    )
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
    unhealthy_ratio: float = _spec(
        1.0, "-", 0.1, 100.0, "ours: innovation test ratio (d^2 / gate) deemed a failure"
    )
    converged_att_sigma_rad: float = _spec(
        0.035, "rad", 1e-4, 1.0, "ours: attitude sigma under which the filter is converged"
    )
    gps_reset_s: float = _spec(
        5.0, "s", 0.1, 60.0, "ours, as PX4 EKF2_NOAID_TOUT: GPS rejected this long -> reset to it"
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


@dataclass(frozen=True)
class Home:
    """Geodetic origin of the local NED frame (the SITL's home)."""

    lat_deg: float = _spec(47.397742, "deg", -90.0, 90.0, "PX4 SITL default home")
    lon_deg: float = _spec(8.545594, "deg", -180.0, 180.0, "PX4 SITL default home")
    alt_m: float = _spec(488.0, "m AMSL", -500.0, 9000.0, "PX4 SITL default home")


@dataclass(frozen=True)
class Preset:
    """Everything a flight needs, under one name."""

    name: str
    vehicle: VehicleParams
    euler: EulerGains
    geometric: GeometricGains
    supervisor: SupervisorParams
    sim: SimParams
    offsets: InitialOffsets
    sensors: SensorParams
    estimator: EstimatorParams
    battery: BatteryParams = BatteryParams()


_PAPER = Preset(
    name="paper",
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
