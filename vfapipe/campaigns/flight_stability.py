"""Linear stability of the trimmed free aircraft and its flight modes, at one point or over sweeps.

Each point: trim (Newton, THEORY §6) -> model relative to trim (eqs. (11)–(13)) -> S_A by central
differences -> eigenvalues -> flight modes named by their rigid-body content
(:mod:`vfapipe.trim.flight_modes`).  Sweeps run in parallel with joblib and resume from their
per-point cache (:mod:`vfapipe.trim.sweep`).
"""

from __future__ import annotations

from typing import Any

import numpy as np

SWEEP_KEYS = {"payload": "masses.payload.mass_kg", "speed": "flight.speed"}
# config sections a stability point depends on (structural model, trim, aerodynamics): its sweep cache key
STABILITY_SECTIONS = ("structure", "masses", "modes", "loads", "engines", "flight", "inputs", "trim", "aerodynamics")


def stability_of(cfg, model, log=None) -> dict[str, Any]:
    """Trim + linearisation + flight modes of one configuration (JSON-able dict)."""
    from vfapipe.aero.model import build_aeroelastic_system, input_mixing
    from vfapipe.structure.convergence import aeroelastic_load_path, solution_warnings
    from vfapipe.trim.flight_modes import flight_mode_analysis
    from vfapipe.trim.perturbation import PerturbationModel
    from vfapipe.trim.solver import solve_trim

    system = build_aeroelastic_system(cfg, model)
    trim = solve_trim(cfg, system, model.mass_properties.mass, log=log)
    g_delta, g_thrust, names = input_mixing(cfg, system.flap_names, list(system.engines.names))
    perturbation = PerturbationModel(system, trim.trim, g_delta, g_thrust, names, jacobian=cfg.trim.jacobian)
    state_matrix, _ = perturbation.linearise()
    eigenvalues, _, modes = flight_mode_analysis(state_matrix, perturbation)
    order = np.argsort(-eigenvalues.real)
    payload = cfg.masses.get(cfg.trim.payload_mass) if cfg.trim.payload_mass else None
    return {
        "payload_kg": float(payload.mass_kg) if payload is not None else 0.0,
        "speed_m_s": float(cfg.flight.speed),
        "alpha_deg": trim.alpha_deg,
        "flap_deg": trim.flap_deg,
        "thrust_per_engine_N": float(np.mean(trim.trim.thrust)),
        "n_states": int(state_matrix.shape[0]),
        "eigenvalues": [[float(z.real), float(z.imag)] for z in eigenvalues[order]],
        "flight_modes": {name: [float(v) for v in mode.eigenvalue] for name, mode in modes.items()},
        "flight_mode_details": {name: mode.as_dict() for name, mode in modes.items()},
        "max_real_part": float(eigenvalues.real.max()),
        "n_modes": int(model.modes.n_modes),
        "warnings": solution_warnings(
            cfg.modes.n_modes, model, aeroelastic_load_path(model, system, trim.trim.state, trim.trim.flaps,
                                                            trim.trim.thrust)
        ),
    }


def stability_point(config_path: str, overrides: list[str]) -> dict[str, Any]:
    """Sweep worker: one point from a config path and overrides (runs in a joblib worker)."""
    from threadpoolctl import threadpool_limits

    from vfapipe.config.loader import load_config
    from vfapipe.structure.model import build_structural_model

    with threadpool_limits(1, "blas"):
        cfg = load_config(config_path, overrides)
        return stability_of(cfg, build_structural_model(cfg))


def instability_onset(values: np.ndarray, growth: np.ndarray) -> float | None:
    """First parameter value where ``growth`` crosses zero upwards (linear interpolation), None if never."""
    for k in range(1, len(values)):
        if growth[k - 1] < 0.0 <= growth[k]:
            return float(values[k - 1] - growth[k - 1] * (values[k] - values[k - 1]) / (growth[k] - growth[k - 1]))
    return None
