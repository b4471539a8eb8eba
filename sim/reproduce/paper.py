"""What the paper reports (Peng et al. 2025), as printed: the numbers ours stand beside."""

from __future__ import annotations

__all__ = [
    "ENDURANCE_MIN",
    "FIGURE6_PSI",
    "MOTOR_ADJUSTMENT_HZ",
    "TABLE6",
    "TABLE7",
    "TABLE8",
    "TABLE8_IMPROVEMENT",
    "TABLE9_CLAIMS",
]

#: Table 8: metric -> trajectory -> (Euler, geometric, proposed), each (mean, std)
TABLE8: dict[str, dict[str, tuple[tuple[float, float], ...]]] = {
    "rmse_m": {
        "T1": ((3.01, 0.12), (0.62, 0.05), (0.50, 0.03)),
        "T2": ((2.87, 0.15), (0.59, 0.06), (0.48, 0.04)),
        "T3": ((3.25, 0.21), (0.71, 0.08), (0.55, 0.05)),
        "T4": ((3.42, 0.18), (0.65, 0.07), (0.53, 0.04)),
    },
    "energy_kj": {
        "T1": ((12.95, 0.35), (4.90, 0.22), (2.65, 0.15)),
        "T2": ((13.05, 0.38), (4.95, 0.24), (2.68, 0.16)),
        "T3": ((13.20, 0.42), (5.10, 0.26), (2.75, 0.18)),
        "T4": ((13.30, 0.40), (5.15, 0.25), (2.80, 0.17)),
    },
    "cpu_ms": {
        "T1": ((266, 12), (1297, 45), (938, 30)),
        "T2": ((270, 14), (1320, 15), (945, 32)),
        "T3": ((285, 18), (1350, 55), (965, 38)),
        "T4": ((275, 15), (1305, 48), (950, 35)),
    },
}

#: Table 8's "Improvement Rate" column [%]: the proposed method against geometric control
TABLE8_IMPROVEMENT: dict[str, dict[str, float]] = {
    "rmse_m": {"T1": 19.4, "T2": 18.6, "T3": 22.5, "T4": 18.5},
    "energy_kj": {"T1": 45.9, "T2": 45.9, "T3": 46.1, "T4": 45.6},
    "cpu_ms": {"T1": 27.7, "T2": 28.4, "T3": 28.5, "T4": 27.2},
}

#: Table 7's "core challenge" figures: (path, quantity) -> value as printed
TABLE7: dict[tuple[str, str], float] = {
    ("T1", "kappa_max_1_m"): 3.5,
    ("T2", "jerk_max_m_s3"): 15.0,
    ("T4", "kappa_avg_1_m"): 2.8,
}

#: Sec. 5: endurance [min] of the DJI airframe, geometric control -> the proposed method
ENDURANCE_MIN: tuple[float, float] = (29.0, 42.0)

#: Sec. 5: motor speed adjustments [Hz], geometric control -> the proposed method (a range)
MOTOR_ADJUSTMENT_HZ: tuple[float, tuple[float, float]] = (50.0, (18.0, 22.0))

#: Figure 6: Psi tier -> time [s] it is reached (the paper's text, on its T3 run)
FIGURE6_PSI: dict[str, float] = {"psi_medium_s": 3.4, "psi_high_s": 6.2}

#: Table 6: P_th -> (false switches per minute, average delay ms, score S)
TABLE6: dict[float, tuple[float, float, float]] = {
    0.50: (3.2, 520.0, 0.60),
    0.65: (0.8, 220.0, 0.67),
    0.70: (0.3, 380.0, 0.88),
}

#: Sec. 4.3 and Sec. 3.4 claims
TABLE9_CLAIMS: dict[str, str] = {
    "false_percent": "dual < 2.1 %, single-threshold > 12 %",
    "lead_warning_to_critical_ms": "warning 1.2 s before the critical state",
    "lead_warning_to_switch_ms": "warning ~200 ms before the switch (Fig. 11)",
    "earlier_than_reactive_ms": "prediction layer switches 0.8 s earlier than reactive",
    "switches": "2.3 +- 0.5 switches (T4, Fig. 11)",
}
