import dataclasses, sys
sys.path.insert(0, __import__("os").path.dirname(__file__))
from ident import same
from autopilot.supervisor import Variant
from mavcontract.presets import get_preset, NOISE_PRESETS
from sim import stretch
import sim.run as sr
sp = dataclasses.replace(NOISE_PRESETS["mems"], gps_rate_hz=7.0, baro_rate_hz=13.0, mag_rate_hz=9.0)
sr.NOISE_PRESETS["odd"] = sp
P = get_preset("paper")
stretch.STOPS = {}
n = bad = 0
for lim in (100.0, 1.0, 0.3, 0.1):
    Pd = dataclasses.replace(P, sim=dataclasses.replace(P.sim, diverged_error_m=lim))
    for traj in ("T1", "T2", "T3", "T4", "BRAKE"):
        for v in (Variant.DUAL, Variant.EULER):
            res = []
            for on in (True, False):
                stretch.ENABLED = on
                res.append(sr.fly(traj, v, Pd, 2, estimator="ekf", noise="odd"))
            d = same(*res); n += 1; bad += d is not None
            if d: print("DIFF", traj, v, lim, d)
            print(traj, v.value, lim, res[0].exit_status.name, len(res[0].log.t), d or "same")
print(f"{n - bad} of {n} identical"); print(stretch.STOPS)
