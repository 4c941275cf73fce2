"""Study: 25-s open-loop δs pulse (2 deg, 1-5 s, outputs every 0.05 s) with the exponential plant integrator
against DOP853 rtol 1e-10; NRMSE per Table 3 output."""
import time

import numpy as np

from studies.plant_integrator_measure import case
from vfapipe.campaigns.open_loop import simulate_full
from vfapipe.campaigns.rom_validation import input_history, nrmse
from vfapipe.config.schema import IntegratorConfig
from vfapipe.trim.perturbation import OUTPUT_NAMES

p, rom, S_A = case()
u = input_history(p.input_names.index("delta_s"), np.deg2rad(2.0), p.n_inputs)
t_eval = np.arange(0.0, 25.0 + 1e-9, 0.05)
S_C = p.outputs_matrix()
out = {}
for name, settings in (("exponential", IntegratorConfig(method="exponential")),
                       ("reference", IntegratorConfig(method="DOP853", rtol=1e-10, atol=1e-12))):
    t0 = time.perf_counter()
    h = simulate_full(p.system, p.trim, p.G_delta, p.G_thrust, u, 25.0, t_eval, integrator=settings)
    out[name] = np.array([S_C @ p.from_full(y) for y in h.y])
    print(name, h.message, h.n_rhs, f"{time.perf_counter() - t0:.1f} s", flush=True)
e = nrmse(out["exponential"], out["reference"])
print({k: float(f"{v:.2g}") for k, v in zip(OUTPUT_NAMES, e, strict=True)})
