"""Throw-away measurement: RHS cost, trim Jacobian spectrum, DOP853 step statistics of the flying-wing plant."""
import pickle
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import scipy.integrate

from vfapipe.config.loader import load_config
from vfapipe.pipeline import rom_from_artefact, stage_reduce

REPO = Path(__file__).resolve().parents[1]
CACHE = Path("/tmp/integ_case.pkl")


def case():
    if CACHE.exists():
        return pickle.loads(CACHE.read_bytes())
    out = Path(tempfile.mkdtemp())
    _, _, perturbation, result = stage_reduce(load_config(REPO / "configs/flying_wing.yaml", []), out, log=lambda m: None)
    data = (perturbation, rom_from_artefact(result.artefact, 15), np.array(result.artefact["S_A"]))
    CACHE.write_bytes(pickle.dumps(data))
    return data


if __name__ == "__main__":
    t0 = time.perf_counter()
    perturbation, rom, S_A = case()
    print("case", time.perf_counter() - t0)
    system = perturbation.system
    trim = perturbation.trim
    y0 = trim.state.copy()
    def f(y):
        return system.rhs(y, trim.flaps, trim.thrust)
    n = 200
    t0 = time.perf_counter()
    for _ in range(n):
        f(y0)
    print("rhs ms", (time.perf_counter() - t0) / n * 1e3, "n state", y0.size)
    print("rhs at trim max", np.max(np.abs(f(y0))))
    h = 1e-7 * np.maximum(1, np.abs(y0))
    t0 = time.perf_counter()
    f0 = f(y0)
    J = np.column_stack([(f(y0 + h[k] * np.eye(y0.size)[k]) - f0) / h[k] for k in range(y0.size)])
    print("fd jac s", time.perf_counter() - t0)
    np.save("/tmp/integ_J.npy", J)
    ev = np.linalg.eigvals(J)
    mag = np.abs(ev)
    zeta = -ev.real / np.maximum(mag, 1e-30)
    order = np.argsort(mag)
    print("max |lambda|", mag.max(), "n > 50", np.sum(mag > 50), "n>200", np.sum(mag > 200), "max real", ev.real.max())
    for k in order[-30:]:
        print(f"  {ev[k]:.4g}  |l|={mag[k]:.4g} zeta={zeta[k]:.3g}")
    big = mag > 50
    print("damping of modes >50 rad/s: min", zeta[big].min(), "median", np.median(zeta[big]))
    # DOP853 over one interval from trim with a flap step
    flaps = trim.flaps + perturbation.G_delta @ np.array([0.01, 0, 0, 0, 0, 0])
    for rtol, atol in ((1e-7, 1e-9), (1e-10, 1e-12)):
        t0 = time.perf_counter()
        sol = scipy.integrate.solve_ivp(lambda t, y: system.rhs(y, flaps, trim.thrust), (0, 1.0), y0, method="DOP853",
                                        rtol=rtol, atol=atol)
        dts = np.diff(sol.t)
        print(f"DOP853 rtol {rtol}: 1 s -> {sol.t.size - 1} steps, nfev {sol.nfev}, median dt {np.median(dts):.4g},"
              f" wall {time.perf_counter() - t0:.2f}")
    sys.exit(0)
