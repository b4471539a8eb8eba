import sys, time, statistics
from autopilot.supervisor import Variant
from mavcontract.presets import get_preset
from sim import stretch
from sim.run import fly
P = get_preset("paper")
traj = sys.argv[1]; N = int(sys.argv[2]); law = Variant(sys.argv[3]) if len(sys.argv) > 3 else Variant.DUAL
fly(traj, law, P, 0, estimator="ekf")
stretch.ENABLED = False; fly(traj, law, P, 0, estimator="ekf")
res = {True: [], False: []}; wall = {True: [], False: []}; cpu = {True: [], False: []}
for i in range(N):
    for on in ((True, False) if i % 2 == 0 else (False, True)):
        stretch.ENABLED = on
        c0 = time.process_time()
        r = fly(traj, law, P, 0, estimator="ekf")
        res[on].append(time.process_time() - c0); wall[on].append(r.wall_s); cpu[on].append(r.cpu_ms)
for on in (False, True):
    x = res[on]
    print(f"{traj} {law.value} stretch={on}: process_time min {min(x)*1e3:.1f} ms median {statistics.median(x)*1e3:.1f} ms; wall_s median {statistics.median(wall[on])*1e3:.1f} ms; cpu_ms median {statistics.median(cpu[on]):.2f} steps {len(r.log.t)}")
print(f"{traj} ratio old/new: min {min(res[False])/min(res[True]):.3f} median {statistics.median(res[False])/statistics.median(res[True]):.3f}")
