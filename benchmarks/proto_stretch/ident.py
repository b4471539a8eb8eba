import math, numpy as np
from autopilot.supervisor import Variant
from mavcontract.presets import get_preset
from sim import stretch
from sim.run import fly
TIMING = {"cpu_ms", "cpu_us_per_step", "est_cpu_ms", "wall_s", "realtime_factor"}
def same(a, b):
    la, lb = a.log, b.log
    for name in ("t", "state", "x_ref", "rotor_n", "law", "p", "psi", "estimate", "nees"):
        x, y = getattr(la, name), getattr(lb, name)
        if (x is None) != (y is None): return name
        if x is not None and (x.shape != y.shape or x.tobytes() != y.tobytes()): return name
    sa, sb = a.summary(), b.summary()
    for k in sa:
        if k in TIMING: continue
        va, vb = sa[k], sb[k]
        if isinstance(va, float) and math.isnan(va) and math.isnan(vb): continue
        if va != vb: return k
    if a.events != b.events: return "events"
    return None
if __name__ == "__main__":
    cases = []
    for traj in ("T1", "T2", "T3", "T4", "T1F", "BRAKE"):
        for v in (Variant.EULER, Variant.GEOMETRIC, Variant.DUAL):
            for seed in range(5):
                cases.append((traj, v, "paper", seed))
        for seed in range(3):
            cases.append((traj, Variant.DUAL, "tuned", seed))
    bad = 0
    stretch.STOPS = {}
    for traj, v, pre, seed in cases:
        stretch.ENABLED = True
        a = fly(traj, v, get_preset(pre), seed, estimator="ekf")
        stretch.ENABLED = False
        b = fly(traj, v, get_preset(pre), seed, estimator="ekf")
        d = same(a, b)
        if d: bad += 1; print("DIFF", traj, v.value, pre, seed, d)
    print(f"{len(cases) - bad} of {len(cases)} identical (stretch on vs off, same process)")
    print(stretch.STOPS)
