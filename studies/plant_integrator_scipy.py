"""Throw-away: scipy Radau/BDF with the trim Jacobian over 0.2-s ZOH intervals (restart every interval)."""
import time

import numpy as np
import scipy.integrate

from studies.plant_integrator_measure import case

perturbation, rom, S_A = case()
system, trim = perturbation.system, perturbation.trim
J = np.load("/tmp/integ_J.npy")
y0 = trim.state.copy()
flaps = trim.flaps + perturbation.G_delta @ np.array([0.01, 0, 0, 0, 0, 0])
def f(t, y):
    return system.rhs(y, flaps, trim.thrust)
ref = scipy.integrate.solve_ivp(f, (0, 1.0), y0, method="DOP853", rtol=1e-10, atol=1e-12, t_eval=np.arange(6) * 0.2)
S_C = perturbation.outputs_matrix()
out_ref = np.array([S_C @ perturbation.from_full(y) for y in ref.y.T])
for method in ("Radau", "BDF"):
    for rtol in (1e-4, 1e-6):
        t0 = time.perf_counter()
        y, nfev, nlu = y0.copy(), 0, 0
        outs = [S_C @ perturbation.from_full(y)]
        for _k in range(5):
            sol = scipy.integrate.solve_ivp(f, (0, 0.2), y, method=method, jac=J, rtol=rtol, atol=rtol * 1e-2)
            y = sol.y[:, -1]
            nfev += sol.nfev
            nlu += sol.nlu
            outs.append(S_C @ perturbation.from_full(y))
        err = np.abs(np.array(outs) - out_ref).max(axis=0) / np.ptp(out_ref, axis=0)
        print(method, rtol, "wall/interval", (time.perf_counter() - t0) / 5, "nfev/int", nfev / 5, "nlu/int", nlu / 5,
              "max rel err", err.max())
