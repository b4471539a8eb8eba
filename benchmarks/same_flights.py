"""Whether this tree flies bit for bit as another checkout does, on this machine.

A speed-up must not change what is computed. Each side flies the same set of
in-process flights (``sim.run.fly``: T1-T4, T1F and BRAKE, on the EKF and on
true state, with NEES, ``--wire``, at rest, look-ahead and the tuned preset) in
its own fresh interpreter with ``PYTHONPATH`` set to its tree (same venv), and
hashes every history each flight logs (true and estimated state, reference,
rotor thrusts, law, P, Psi, NEES). Prints one line per flight and exits 1 if
any differs. Run it on one machine: the last bits of a flight depend on the
BLAS kernels numpy and numba call, so hashes from different CPUs need not agree.

    python benchmarks/same_flights.py --base /work/campaign-base
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent.parent

_RUN = r"""
import hashlib, json
import numpy as np
from autopilot.supervisor import Variant
from mavcontract.presets import get_preset
from sim.run import fly
E, V = "ekf", Variant
cases = [("T2", V.DUAL, "paper", 0, E, {}), ("T2", V.DUAL, "paper", 3, E, {}),
         ("T1F", V.DUAL, "paper", 1, E, {}), ("T3", V.GEOMETRIC, "paper", 2, E, {}),
         ("BRAKE", V.DUAL, "paper", 0, E, {}), ("T4", V.EULER, "paper", 4, E, {}),
         ("T2", V.DUAL, "paper", 0, "truth", {}), ("T3", V.DUAL, "paper", 1, "truth", {}),
         ("T1", V.DUAL, "paper", 5, E, {"record_nees": True}),
         ("T2", V.DUAL, "paper", 0, E, {"wire_codec": True, "duration_s": 4.0}),
         ("T2", V.DUAL, "paper", 0, E, {"at_rest": True}),
         ("T1F", V.DUAL, "paper", 0, E, {"lookahead_s": 0.3}),
         ("T2", V.DUAL, "tuned", 0, E, {})]
out = {}
for traj, law, preset, seed, est, kw in cases:
    r = fly(traj, law, get_preset(preset), seed, estimator=est, **kw)
    h = hashlib.sha256()
    log = r.log
    for a in (log.state, log.x_ref, log.rotor_n, log.law, log.p, log.psi, log.estimate, log.nees):
        if a is not None:
            h.update(np.ascontiguousarray(a).tobytes())
    name = f"{traj} {law.value} {preset} seed {seed} {est} {' '.join(sorted(kw))}".rstrip()
    out[name] = h.hexdigest()[:16]
print("RESULT " + json.dumps(out))
"""


def hashes(tree: Path) -> dict[str, str]:
    """The flights' history hashes, flown by a fresh interpreter on ``tree``."""
    env = dict(os.environ, PYTHONPATH=str(tree))
    proc = subprocess.run([sys.executable, "-c", _RUN], cwd=tree, env=env,
                          capture_output=True, text=True, timeout=600, check=True)  # fmt: skip
    line = next(x for x in proc.stdout.splitlines() if x.startswith("RESULT "))
    return json.loads(line[len("RESULT ") :])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", type=Path, required=True, help="the other checkout (its root)")
    args = ap.parse_args()
    this, base = hashes(HERE), hashes(args.base.resolve())
    for name, digest in this.items():
        same = "same" if base.get(name) == digest else f"DIFFERS (base {base.get(name)})"
        print(f"  {name}: {digest} {same}")
    differ = sum(base.get(k) != v for k, v in this.items())
    print(f"{len(this) - differ} of {len(this)} flights bit-identical to {args.base}")
    sys.exit(1 if differ else 0)


if __name__ == "__main__":
    main()
