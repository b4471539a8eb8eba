import collections
from autopilot.supervisor import Variant
from mavcontract.presets import get_preset
from sim import stretch
from sim.run import fly
P = get_preset("paper")
orig = stretch.Stretcher.run
for traj in ("T2", "T3", "T4"):
    calls = collections.Counter(); zero = collections.Counter(); lens = collections.Counter(); kinds = collections.Counter(); steps = [0]
    def run(self, j, z):
        r = orig(self, j, z)
        reason = stretch.REASONS[self.n[stretch.I_REASON]]
        calls[reason] += 1; lens[r[0]] += 1; kinds[r[1]] += 1; steps[0] += r[0]
        if r[0] == 0: zero[reason] += 1
        return r
    stretch.Stretcher.run = run
    res = fly(traj, Variant.DUAL, P, 0, estimator="ekf")
    print(f"{traj} switched paper seed 0 EKF: {len(res.log.t)} steps flown, {steps[0]} in the kernel ({100*steps[0]/len(res.log.t):.1f}%), {sum(calls.values())} kernel calls")
    print("  stops by reason:", dict(calls)); print("  of which with 0 steps done:", dict(zero))
    print("  kinds (0 clean, 1 after estimator, 2 after controller):", dict(kinds)); print("  steps per call:", dict(sorted(lens.items())))
    stretch.Stretcher.run = orig
