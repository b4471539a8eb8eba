import time
from autopilot.supervisor import Variant
from mavcontract.presets import get_preset
from sim import stretch
from sim.run import fly
P = get_preset("paper")
fly("T2", Variant.DUAL, P, 0, estimator="ekf")
orig = stretch.Stretcher.run
acc = [0, 0, 0, 0]
def run(self, j, z):
    t0 = time.perf_counter_ns()
    r = orig(self, j, z)
    acc[3] += time.perf_counter_ns() - t0
    acc[0] += int(self.n[stretch.I_CTRL_NS]); acc[1] += int(self.n[stretch.I_EST_NS]); acc[2] += r[0]
    return r
stretch.Stretcher.run = run
for i in range(6):
    acc[:] = [0, 0, 0, 0]
    stretch.ENABLED = True
    a = fly("T2", Variant.DUAL, P, 0, estimator="ekf")
    stretch.ENABLED = False
    b = fly("T2", Variant.DUAL, P, 0, estimator="ekf")
    print(f"kernel steps {acc[2]}: ctrl {acc[0]/acc[2]/1e3:.2f} us/step est {acc[1]/acc[2]/1e3:.2f} us/step, run() {acc[3]/acc[2]/1e3:.2f} us/step; flight cpu_ms new {a.cpu_ms:.2f} old {b.cpu_ms:.2f}; est_cpu_ms new {a.est_cpu_ms:.2f} old {b.est_cpu_ms:.2f}; wall new {a.wall_s*1e3:.1f} old {b.wall_s*1e3:.1f}")
