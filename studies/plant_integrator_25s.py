"""Study: 25-s closed loop (nonlinear MPC, q11(0) = 1) with the exponential plant integrator (default tolerances),
DOP853 rtol 1e-7 (the old campaign path) and the DOP853 rtol 1e-10 reference; NRMSE per Table 3 output.

Usage: python -m studies.plant_integrator_25s [closed|open|diverge]
"""
import json
import sys

import numpy as np

from studies.plant_integrator_measure import case
from vfapipe.campaigns.closed_loop import closed_loop, phugoid_initial_condition
from vfapipe.campaigns.rom_validation import nrmse
from vfapipe.config.schema import IntegratorConfig
from vfapipe.trim.perturbation import OUTPUT_NAMES

kind = sys.argv[1] if len(sys.argv) > 1 else "closed"
perturbation, rom, S_A = case()
q11, controller = {"closed": (1.0, "nonlinear"), "diverge": (3.0, "open"), "open": (1.0, "open")}[kind]
q0 = phugoid_initial_condition(perturbation, S_A, q11)
runs = {}
for name, settings in (
    ("exponential", IntegratorConfig(method="exponential")),
    ("dop853_1e-7", IntegratorConfig(method="DOP853", rtol=1e-7, atol=1e-9)),
    ("reference_dop853_1e-10", IntegratorConfig(method="DOP853", rtol=1e-10, atol=1e-12)),
):
    r = closed_loop(perturbation, rom, q0, controller, duration=25.0, integrator=settings)
    runs[name] = r
    print(f"{name}: {r.status}, {r.t.size} samples, last t {r.t[-1] if r.t.size else None}, n_rhs {r.n_rhs}, "
          f"wall {r.wall_time_s:.1f} s", flush=True)
ref = runs["reference_dop853_1e-10"]
summary = {}
for name, r in runs.items():
    m = min(r.t.size, ref.t.size)
    e = nrmse(r.outputs[:m], ref.outputs[:m])
    summary[name] = {"status": r.status, "last_t": float(r.t[-1]), "n_rhs": int(r.n_rhs), "wall_s": r.wall_time_s,
                     "nrmse": dict(zip(OUTPUT_NAMES, [float(x) for x in e], strict=True))}
    print(name, "max NRMSE", np.nanmax(e))
out = f"/tmp/integ_25s_{kind}.json"
with open(out, "w") as fh:
    json.dump(summary, fh, indent=1)
print("written", out)
