"""Study: exponential (ETDRK4) vs DOP853 plant integration, against a DOP853 rtol 1e-10 reference.

Usage: python -m studies.plant_integrator_compare [closed|open|diverge] [duration]
"""
import sys
import time

import numpy as np

from studies.plant_integrator_measure import case
from vfapipe.campaigns.closed_loop import closed_loop, phugoid_initial_condition
from vfapipe.campaigns.rom_validation import nrmse
from vfapipe.config.schema import IntegratorConfig

REFERENCE = IntegratorConfig(method="DOP853", rtol=1e-10, atol=1e-12)


def run(kind, duration, settings):
    perturbation, rom, S_A = case()
    if kind == "closed":
        q0, controller = phugoid_initial_condition(perturbation, S_A, 1.0), "nonlinear"
    elif kind == "diverge":
        q0, controller = phugoid_initial_condition(perturbation, S_A, 6.0), "open"
    return closed_loop(perturbation, rom, q0, controller, duration=duration, integrator=settings)


if __name__ == "__main__":
    kind, duration = sys.argv[1], float(sys.argv[2])
    cases = [IntegratorConfig(method="exponential", rtol=r, atol=r * 1e-2) for r in (1e-4, 1e-6, 1e-8)]
    cases.append(IntegratorConfig(method="DOP853", rtol=1e-7, atol=1e-9))
    if "--ref" in sys.argv:
        cases.append(REFERENCE)
    results = {}
    for settings in cases:
        t0 = time.perf_counter()
        result = run(kind, duration, settings)
        results[(settings.method, settings.rtol)] = result
        print(f"{settings.method} rtol {settings.rtol:g}: {result.status}, {result.t.size} samples, "
              f"n_rhs {result.n_rhs}, wall {time.perf_counter() - t0:.2f} s", flush=True)
    if "--ref" in sys.argv:
        ref = results[("DOP853", 1e-10)]
        for key, result in results.items():
            m = min(ref.t.size, result.t.size)
            print(key, "NRMSE max", np.nanmax(nrmse(result.outputs[:m], ref.outputs[:m])),
                  "last t", result.t[-1], "ref last t", ref.t[-1])
