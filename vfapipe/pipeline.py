"""Staged, cached pipeline: each stage writes one HDF5 artefact under the case directory.

    build-model  -> modes.h5      (config sections: structure, masses, modes)
    assemble     -> intrinsic.h5  (modes.h5)
    static       -> static.h5     (modes.h5; loads, flight, static)
    vibrate      -> vibration.h5  (modes.h5; loads, flight, static, integrator, vibration)
    trim         -> trim.h5       (modes.h5; structure, masses, loads, engines, flight, inputs, trim)

A stage is reused only if its config section, the digests of its upstream artefacts and
its code version match the provenance stored in the artefact (see :mod:`vfapipe.io.artefacts`). A stage's code
version (:func:`stage_code`) hashes only the modules its entry function in :data:`STAGE_CODE` can import (static
import graph, :func:`vfapipe.io.hashing.dependency_closure`): an edit under ``vfapipe/control/`` keeps modes, trim
and ROM and re-runs the closed-loop stages.
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from vfapipe.config.errors import ConfigError
from vfapipe.config.loader import config_section_dict
from vfapipe.config.schema import ModelConfig
from vfapipe.config.sections import MODES_SECTIONS, REDUCE_SECTIONS, TRIM_SECTIONS, TURNS_SECTIONS
from vfapipe.io.artefacts import Artefact, Dataset, Provenance, run_stage
from vfapipe.io.hashing import code_version
from vfapipe.structure import couplings
from vfapipe.structure.fe import assemble
from vfapipe.structure.mesh import build_mesh, check_mesh_size
from vfapipe.structure.model import (
    MassProperties,
    StructuralModel,
    build_structural_model,
    modes_datasets,
    modes_from_artefact,
)
from vfapipe.structure.modes import total_mass_properties

Log = Callable[[str], None]

STAGE_CODE: dict[str, str] = {
    "build-model": "pipeline:stage_modes",
    "assemble": "pipeline:stage_intrinsic",
    "static": "pipeline:stage_static",
    "vibrate": "pipeline:stage_vibration",
    "trim": "pipeline:stage_trim",
    "reduce": "pipeline:stage_reduce",
    "simulate": "pipeline:stage_simulation",
    "disturbance": "pipeline:stage_disturbance",
    "stability_regions": "pipeline:stage_stability_regions",
    "turns": "pipeline:stage_turns",
    "track": "pipeline:stage_tracking",
    "gust": "pipeline:stage_gust",
    "stability": "campaigns.flight_stability:stability_point",  # the points of `vfa stability --sweep`
}
"""Cached stage (provenance name) -> its entry function ("module:function" inside ``vfapipe``; not spelt
"vfapipe.…", which would read as a dynamic import of every entry by every stage); the stage's code version covers
the modules that function can import (tests/io/test_stage_code.py checks them against the modules a run imports)."""


def stage_code(stage: str) -> str:
    """Code version of one cached stage: the hash of the sources its :data:`STAGE_CODE` entry can import."""
    return code_version(f"vfapipe.{STAGE_CODE[stage]}")


@dataclass(frozen=True)
class StageResult:
    artefact: Artefact
    recomputed: bool


def case_directory(cfg: ModelConfig, out: str | Path | None) -> Path:
    """Default ``results/<case name>/``."""
    return Path(out) if out is not None else Path("results") / cfg.name


def stage_modes(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print) -> tuple[StructuralModel, StageResult]:
    """FE normal modes -> intrinsic modes, cached in ``modes.h5``."""
    check_mesh_size(cfg)  # a mesh the machine cannot analyse is a config error before the stage starts
    path = out_dir / "modes.h5"
    provenance = Provenance.make("build-model", config_section_dict(cfg, *MODES_SECTIONS), {}, stage_code("build-model"))
    built: list[StructuralModel] = []

    def compute():
        model = build_structural_model(cfg)
        built.append(model)
        return modes_datasets(model)

    artefact, recomputed = run_stage("build-model", path, provenance, compute, force=force, log=log)
    if built:
        return built[0], StageResult(artefact, recomputed)
    mesh, fe, mass_properties = _mesh_and_fe(cfg)
    model = StructuralModel(
        mesh=mesh,
        fe=fe,
        modes=modes_from_artefact(artefact),
        mass_properties=mass_properties,
        fe_omega_squared=artefact["fe_omega_squared"],
    )
    return model, StageResult(artefact, recomputed)


MESH_SECTIONS = ("structure", "masses")  # what build_mesh reads


def _mesh_and_fe(cfg: ModelConfig):
    """(mesh, FE model, mass properties) of the config's structure and masses, built once per process and content
    of those sections (every stage of a `vfa paper` run rebuilds the model from ``modes.h5``)."""
    from vfapipe.io.hashing import stable_hash

    key = stable_hash(config_section_dict(cfg, *MESH_SECTIONS))
    if key not in _MESHES:
        mesh = build_mesh(cfg)
        fe = assemble(mesh)
        if len(_MESHES) >= 8:
            _MESHES.pop(next(iter(_MESHES)))
        _MESHES[key] = mesh, fe, MassProperties(*total_mass_properties(mesh, fe))
    return _MESHES[key]


_MESHES: dict[str, tuple] = {}


def stage_intrinsic(
    cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print
) -> tuple[StructuralModel, dict[str, np.ndarray], StageResult]:
    """Dense coupling tensors Gamma1, Gamma2 (eq. (2)), cached in ``intrinsic.h5``."""
    model, modes_result = stage_modes(cfg, out_dir, force=force, log=log)
    path = out_dir / "intrinsic.h5"
    provenance = Provenance.make("assemble", {}, {"modes.h5": modes_result.artefact.path}, stage_code("assemble"))

    def compute():
        g1 = couplings.gamma1(model.modes)
        g2 = couplings.gamma2(model.modes, model.mesh.length)
        datasets = {
            "gamma1": Dataset(g1, "1/sqrt(kg)", "(N, N, N) Gamma1_ijk = sum_n phi1_i . L1(phi1_j) psi1_k"),
            "gamma2": Dataset(g2, "1/sqrt(kg)", "(N, N, N) Gamma2_ijk = sum_e ds phi1_i . L2(phi2_j) psi2_k"),
            "omega": Dataset(model.modes.omega, "rad/s", "(N,) natural frequencies"),
        }
        return datasets, {"n_modes": int(model.modes.n_modes), "n_rigid": int(model.modes.n_rigid)}

    artefact, recomputed = run_stage("assemble", path, provenance, compute, force=force, log=log)
    tensors = {"gamma1": artefact["gamma1"], "gamma2": artefact["gamma2"]}
    return model, tensors, StageResult(artefact, recomputed)


def _structural_case(
    stage: str,
    filename: str,
    sections: tuple[str, ...],
    cfg: ModelConfig,
    out_dir: Path,
    compute: Callable[[StructuralModel], tuple[dict, dict]],
    force: bool,
    log: Log,
) -> tuple[StructuralModel, StageResult]:
    """A case stage that reads ``modes.h5`` and depends on the given config sections."""
    model, modes_result = stage_modes(cfg, out_dir, force=force, log=log)
    provenance = Provenance.make(stage, config_section_dict(cfg, *sections), {"modes.h5": modes_result.artefact.path},
                                 stage_code(stage))
    artefact, recomputed = run_stage(stage, out_dir / filename, provenance, lambda: compute(model), force=force, log=log)
    return model, StageResult(artefact, recomputed)


def stage_static(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """Nonlinear static solution (``static.h5``); key figures in the artefact attributes."""
    from vfapipe.structure.cases import run_static, static_datasets, static_warnings

    def compute(model: StructuralModel):
        case = run_static(cfg, model, log=log)
        attrs = {
            "n_modes": int(model.modes.n_modes),
            "warnings": static_warnings(cfg, model, case),
            "converged": bool(case.solution.converged),
            "iterations": int(case.solution.iterations),
            "residual": float(case.solution.residual),
            "displacements_m": case.displacements,
            "rotations_rad": case.rotations,
        }
        return static_datasets(case), attrs

    return _structural_case("static", "static.h5", ("loads", "flight", "static"), cfg, out_dir, compute, force, log)


def stage_vibration(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """Undamped free vibration (``vibration.h5``); key figures in the artefact attributes."""
    from vfapipe.structure.cases import (
        energy_balance,
        run_vibration,
        system_from_config,
        vibration_datasets,
        vibration_warnings,
    )

    def compute(model: StructuralModel):
        case = run_vibration(cfg, model, log=log)
        warnings, load_path = vibration_warnings(cfg, model, case)
        attrs = {
            "n_modes": int(model.modes.n_modes),
            "warnings": warnings,
            **load_path,
            "status": "completed" if case.history.success else case.history.message,
            "final_time_s": float(case.history.t[-1]),
            "energy_initial_J": float(case.energy[0]),
            **energy_balance(case),
            "rhs_evaluations": int(case.history.n_rhs),
        }
        return vibration_datasets(case, system_from_config(cfg, model).layout), attrs

    sections = ("loads", "flight", "static", "integrator", "vibration")
    return _structural_case("vibrate", "vibration.h5", sections, cfg, out_dir, compute, force, log)


def stage_trim(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """Straight level trim (``trim.h5``): trim state, controls, deformed shape, power balance."""
    from vfapipe.aero.model import build_aeroelastic_system
    from vfapipe.structure.convergence import aeroelastic_load_path, solution_warnings
    from vfapipe.trim.solver import solve_trim, trim_summary

    def compute(model: StructuralModel):
        system = build_aeroelastic_system(cfg, model)
        result = solve_trim(cfg, system, model.mass_properties.mass, log=log)
        structure = system.structure
        _, q2, t0, r0 = structure.split(result.trim.state[: system.n_structural])
        shape = structure.shape(q2, t0, r0)
        attrs = trim_summary(cfg, model, system, result) | {
            "history": result.history,
            "flap_names": list(system.flap_names),
            "engine_names": list(system.engines.names),
            "n_modes": int(model.modes.n_modes),
            "warnings": solution_warnings(
                cfg.modes.n_modes, model,
                aeroelastic_load_path(model, system, result.trim.state, result.trim.flaps, result.trim.thrust),
            ),
        }
        datasets = {
            "state": Dataset(result.trim.state, "SI", "full aeroelastic state [q1 | q2 | quat | r0 | lambda] at trim"),
            "flaps": Dataset(result.trim.flaps, "rad", "(n_flaps,) trim flap deflections, TE down > 0"),
            "thrust": Dataset(result.trim.thrust, "N", "(n_engines,) trim thrust per engine"),
            "pitch": Dataset(np.array(result.trim.pitch), "rad", "trim pitch attitude (nose up > 0)"),
            "node_positions": Dataset(shape.positions, "m", "(Nn, 3) deformed node positions, inertial axes"),
            "node_frames": Dataset(shape.frames, "", "(Nn, 3, 3) deformed node frames"),
        }
        return datasets, attrs

    return _structural_case("trim", "trim.h5", TRIM_SECTIONS, cfg, out_dir, compute, force, log)


def trim_state_from_artefact(artefact: Artefact):
    from vfapipe.trim.state import TrimState

    return TrimState(
        state=artefact["state"],
        flaps=artefact["flaps"],
        thrust=artefact["thrust"],
        pitch=float(artefact["pitch"]),
        residual=float(artefact.attrs["residual"]),
    )


def perturbation_model_at_trim(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """(structural model, aeroelastic system, perturbation model, trim artefact) from the cached trim stage."""
    from vfapipe.aero.model import build_aeroelastic_system, input_mixing
    from vfapipe.trim.outputs import resolve_outputs
    from vfapipe.trim.perturbation import PerturbationModel

    check_mesh_size(cfg)
    output_set = resolve_outputs(cfg.outputs, _mesh_and_fe(cfg)[0])  # config errors before any stage runs
    model, trim_result = stage_trim(cfg, out_dir, force=force, log=log)
    system = build_aeroelastic_system(cfg, model)
    g_delta, g_thrust, names = input_mixing(cfg, system.flap_names, list(system.engines.names))
    trim = trim_state_from_artefact(trim_result.artefact)
    perturbation = PerturbationModel(system, trim, g_delta, g_thrust, names, jacobian=cfg.trim.jacobian,
                                     output_set=output_set)
    return model, system, perturbation, trim_result


def stage_reduce(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """Linear model at trim, balanced ROMs and reduced quadratic tensors (``rom.h5``)."""
    from vfapipe.rom.model import bode_errors, reduce

    if not cfg.inputs:
        raise ConfigError("inputs", "the case has no input channels; `vfa reduce` (and every stage after it) needs "
                          "at least one", "define channels under `inputs` (the flaps and engines they drive)")
    model, system, perturbation, trim_result = perturbation_model_at_trim(cfg, out_dir, force, log)
    settings = cfg.reduction
    specs = sorted({(spec.size, spec.frequency_limit_rad_s, spec.selection, spec.gust_weight,
                     tuple(spec.gust_directions)) for spec in settings.roms})
    sizes = [size for size, *_ in specs]
    if len(set(sizes)) != len(sizes):
        raise ConfigError("reduction.roms", "two ROMs have the same size", "give each ROM a distinct size")
    provenance = Provenance.make(
        "reduce", config_section_dict(cfg, *REDUCE_SECTIONS), {"trim.h5": trim_result.artefact.path},
        stage_code("reduce"),
    )

    def compute():
        red = reduce(perturbation, specs, settings.unstable_margin, settings.polarisation_step,
                     control_coupling=settings.control_coupling)
        omegas = np.logspace(-2, np.log10(settings.bode_max_frequency_rad_s), 100)
        lin = red.linear
        datasets = {
            "S_A": Dataset(lin.S_A, "SI", "(Nq, Nq) linear state matrix at trim (eq. (13))"),
            "S_B": Dataset(lin.S_B, "SI", "(Nq, n_u) input matrix, the `inputs` channels"),
            "S_C": Dataset(lin.S_C, "SI", "(n_y, Nq) the configured `outputs`"),
            "hankel_singular_values": Dataset(red.hankel_singular_values, "", "stable part, descending"),
            "full_poles": Dataset(red.full_poles, "1/s", "eigenvalues of S_A"),
        }
        attrs = {
            "rom_sizes": sizes,
            "n_full_states": int(lin.n_states),
            "n_unstable": int(red.n_unstable),
            "input_names": lin.input_names,
            "output_names": lin.output_names,
            "output_units": list(perturbation.output_units),
            "bode_errors": {},
            "frequency_limits_rad_s": {str(size): band for size, band, *_ in specs},
            "selections": {str(size): selection for size, _, selection, *_ in specs},
            "gust_balancing": {str(size): {"weight": weight, "directions": list(directions)}
                               for size, _, _, weight, directions in specs if weight is not None},
        }
        for size, rom in red.roms.items():
            group = f"rom_{size}"
            datasets[f"{group}/A"] = Dataset(rom.A_r, "SI", "(Ns, Ns) S_rA")
            datasets[f"{group}/B"] = Dataset(rom.B_r, "SI", "(Ns, 6) S_rB")
            datasets[f"{group}/C"] = Dataset(rom.C_r, "SI", "(10, Ns) S_rC")
            datasets[f"{group}/Q"] = Dataset(rom.Q_r, "SI", "(Ns, Ns, Ns) Q_r of eq. (18), symmetric in j, k")
            datasets[f"{group}/R"] = Dataset(rom.R, "", "(Ns, Nq) projection s = R q")
            datasets[f"{group}/R_pinv"] = Dataset(rom.R_pinv, "", "(Nq, Ns) q ~ R_pinv s, R R_pinv = I")
            datasets[f"{group}/poles"] = Dataset(red.balanced[size].poles, "1/s", "eigenvalues of S_rA")
            if rom.N_r is not None:
                datasets[f"{group}/N"] = Dataset(rom.N_r, "SI", "(Ns, Ns, 6) state-input coupling N_r")
            attrs["bode_errors"][str(size)] = bode_errors(lin, rom, omegas)
        return datasets, attrs

    artefact, recomputed = run_stage("reduce", out_dir / "rom.h5", provenance, compute, force=force, log=log)
    return model, system, perturbation, StageResult(artefact, recomputed)


def rom_balancing(artefact: Artefact, size: int) -> str | float:
    """How the ``size``-state ROM of a ``rom.h5`` artefact was balanced: "classical" (balanced truncation ranked
    by Hankel singular values, the seed's recipe) or its controllability band limit [rad/s]."""
    band = artefact.attrs.get("frequency_limits_rad_s", {}).get(str(size))
    return "classical" if band is None else float(band)


def rom_basis(artefact: Artefact, size: int) -> dict[str, Any]:
    """{"size", "balancing"} of the ROM a closed-loop campaign used (its JSON and HDF5 ``rom_basis``)."""
    return {"size": int(size), "balancing": rom_balancing(artefact, size)}


def rom_from_artefact(artefact: Artefact, size: int):
    from vfapipe.rom.quadratic import QuadraticROM

    g = f"rom_{size}"
    if f"{g}/A" not in artefact.datasets:
        raise ConfigError("--rom-size", f"no ROM of size {size} in {artefact.path}",
                          f"use one of {artefact.attrs['rom_sizes']} or add a RomSpec of that size to reduction.roms")
    d = artefact.datasets
    return QuadraticROM(A_r=d[f"{g}/A"], B_r=d[f"{g}/B"], C_r=d[f"{g}/C"], Q_r=d[f"{g}/Q"], R=d[f"{g}/R"],
                        R_pinv=d[f"{g}/R_pinv"], N_r=d.get(f"{g}/N"))


def stage_simulation(
    cfg: ModelConfig,
    out_dir: Path,
    model_name: str,
    rom_size: int | None,
    channel: str,
    amplitude: float,
    force: bool = False,
    log: Log = print,
) -> StageResult:
    """Open-loop response of one model to a 1-cos pulse on one input channel (``simulations/*.h5``)."""
    from vfapipe.campaigns.rom_validation import MODELS, input_history, simulate

    if model_name not in MODELS:
        raise ConfigError("--model", f"unknown model '{model_name}'", f"use one of {', '.join(MODELS)}")
    if channel not in cfg.inputs:  # checked before any stage runs
        raise ConfigError("--input", f"unknown input channel '{channel}'", f"use one of {', '.join(cfg.inputs)}")
    structural_model, _, perturbation, rom_result = stage_reduce(cfg, out_dir, force=False, log=log)
    art = rom_result.artefact
    names = list(art.attrs["input_names"])
    if channel not in names:
        raise ConfigError("--input", f"unknown input channel '{channel}'", f"use one of {', '.join(names)}")
    uses_rom = model_name.startswith("rom")
    size = rom_size if rom_size is not None else min(art.attrs["rom_sizes"])
    rom = rom_from_artefact(art, size) if uses_rom else None
    sim = cfg.simulation
    tag = f"{model_name}{'_' + str(size) if uses_rom else ''}_{channel}_{amplitude:.6g}"
    provenance = Provenance.make(
        "simulate",
        {"simulation": config_section_dict(cfg, "simulation"), "model": model_name, "size": size if uses_rom else None,
         "channel": channel, "amplitude": amplitude,
         "integrator": config_section_dict(cfg, "integrator") if model_name == "full" else None},
        {"rom.h5": art.path},
        stage_code("simulate"),
    )

    def compute():
        t_eval = np.arange(0.0, sim.duration_s + 0.5 * sim.output_dt_s, sim.output_dt_s)
        u = input_history(names.index(channel), amplitude, len(names), sim.pulse_start_s, sim.pulse_duration_s)
        response = simulate(model_name, perturbation, (art["S_A"], art["S_B"], art["S_C"]), rom, u, t_eval,
                            control_coupling=cfg.reduction.control_coupling, integrator=cfg.integrator)
        datasets = {
            "t": Dataset(response.t, "s", "(T,) output times"),
            "outputs": Dataset(response.outputs, "Table 3 units", "(T, 10) outputs relative to trim (Table 3)"),
            "inputs": Dataset(response.inputs, "Table 2 units", "(T, 6) input increments (Table 2)"),
        }
        attrs = {"model": model_name, "status": response.status, "channel": channel, "amplitude": amplitude,
                 "output_names": list(art.attrs["output_names"]), "rom_size": size if uses_rom else 0}
        if response.full_states is not None:
            warnings, figures = simulation_load_path(cfg, structural_model, perturbation, u, response.t,
                                                     response.full_states)
            attrs |= {"warnings": warnings, **figures}
        return datasets, attrs

    artefact, recomputed = run_stage(
        f"simulate {tag}", out_dir / "simulations" / f"{tag}.h5", provenance, compute, force=force, log=log
    )
    return StageResult(artefact, recomputed)


def simulation_load_path(cfg: ModelConfig, model: StructuralModel, perturbation, u, t: np.ndarray,
                         states: np.ndarray, samples: int = 200) -> tuple[list[str], dict]:
    """(warnings, figures) of the d'Alembert load-path check over a full-order open-loop motion (states (T', n) at
    the first T' times t): strip, gravity and thrust loads minus the inertial loads, at up to ``samples`` instants
    (:func:`vfapipe.structure.convergence.aeroelastic_load_path_loads`, :func:`~vfapipe.structure.convergence.
    motion_load_path`)."""
    from vfapipe.structure.convergence import aeroelastic_load_path_loads, motion_load_path, solution_warnings

    if states.shape[0] == 0:
        return [], {}
    system, trim = perturbation.system, perturbation.trim
    chosen = np.unique(np.linspace(0, states.shape[0] - 1, min(states.shape[0], samples)).astype(int))
    pairs = []
    for k in chosen:
        inputs = u(float(t[k]))
        flaps, thrust = trim.flaps + perturbation.G_delta @ inputs, trim.thrust + perturbation.G_thrust @ inputs
        rate = system.rhs(states[k], flaps, thrust)
        pairs.append(aeroelastic_load_path_loads(model, system, states[k], flaps, thrust, rate))
    carried, required = (np.array(side) for side in zip(*pairs, strict=True))
    check, instant = motion_load_path(carried, required, model.mesh.rigid)
    worst = float(t[chosen[instant]])
    warnings = solution_warnings(cfg.modes.n_modes, model, check)
    figures = {"load_path_moment_error": check.moment_error, "load_path_force_error": check.force_error,
               "load_path_worst_time_s": worst}
    return [w.replace("of this solution", f"of this motion at t = {worst:.3g} s") for w in warnings], figures


@functools.lru_cache(maxsize=2)
def closed_loop_case(config_path: str, overrides: tuple[str, ...], out_dir: str, rom_digest: str):
    """The closed-loop campaign case (:class:`~vfapipe.campaigns.mpc_campaigns.ClosedLoopCase`) rebuilt from
    the cached stages, once per process, config and ``rom.h5`` digest (handed to the sweep workers)."""
    from vfapipe.campaigns.mpc_campaigns import case_from_artefact
    from vfapipe.campaigns.output_feedback import rom_turbulence_process_noise, uses_turbulence_noise
    from vfapipe.config.loader import load_config

    cfg = load_config(config_path, list(overrides))
    _, _, perturbation, result = stage_reduce(cfg, Path(out_dir), log=lambda message: None)
    rom = rom_from_artefact(result.artefact, cfg.control.rom_size)
    noise = (rom_turbulence_process_noise(perturbation, rom, cfg.gusts, cfg.control.dt_s)
             if uses_turbulence_noise(cfg.control, "disturbance") else None)
    return case_from_artefact(perturbation, rom, result.artefact, cfg.control, cfg.integrator,
                              rti_basis=_rti_basis(result.artefact, cfg), sensors=cfg.sensors, process_noise=noise)


def _rti_basis(artefact, cfg: ModelConfig):
    """The "rti" controller's ROM (`control.rti_basis_size`), None if that size is not built (then the campaign's
    :func:`~vfapipe.campaigns.mpc_campaigns.check_rti` refuses an "rti" run)."""
    size = cfg.control.rti_basis_size
    return rom_from_artefact(artefact, size) if size in artefact.attrs["rom_sizes"] else None


def _closed_loop_campaign(
    stage: str,
    filename: str,
    cfg: ModelConfig,
    config_path: str | Path,
    overrides: list[str],
    out_dir: Path,
    controllers: list[str],
    points_of: Callable,
    assemble_artefact: Callable,
    amplitudes: str,
    n_jobs: int,
    backend: str | None,
    force: bool,
    log: Log,
) -> tuple[StageResult, int]:
    """A closed-loop campaign (seed Section IV.C.2) over cached sweep points, collected in one artefact under
    ``closed_loop/``; returns (result, number of runs computed now)."""
    from vfapipe.campaigns.mpc_campaigns import (
        case_from_artefact,
        check_control,
        check_initial_conditions,
        check_rti,
        monte_carlo_points,
        output_feedback_artefact,
        run_points,
    )
    from vfapipe.campaigns.output_feedback import (
        check_feedback_controllers,
        check_output_feedback,
        output_units,
        uses_turbulence_noise,
    )
    from vfapipe.control.interface import controller_sources

    check_control(cfg, amplitudes)
    check_feedback_controllers(cfg.control, controllers)
    if "rti" in controllers:
        check_rti(cfg)
    structural_model, _, perturbation, rom_result = stage_reduce(cfg, out_dir, force=False, log=log)
    estimated = cfg.control.feedback == "estimated"
    check_output_feedback(cfg.control, cfg.sensors, perturbation.output_names, output_units(perturbation.output_names),
                          controllers)
    provenance = Provenance.make(
        stage,
        {"control": config_section_dict(cfg, "control"), "controllers": controllers,
         "controller_sources": controller_sources(controllers),
         "integrator": config_section_dict(cfg, "integrator"),
         **({"sensors": config_section_dict(cfg, "sensors")} if estimated else {}),
         **({"gusts": config_section_dict(cfg, "gusts")} if uses_turbulence_noise(cfg.control, stage) else {})},
        {"rom.h5": rom_result.artefact.path},
        stage_code(stage),
    )
    computed = [0]

    def compute():
        base_points = points_of(cfg.control, controllers)
        check_initial_conditions(perturbation, rom_result.artefact["S_A"], base_points, cfg.control.v2_per_q11_m_s)
        points = monte_carlo_points(base_points, cfg.control, cfg.sensors)
        records, computed[0] = run_points(
            config_path, overrides, out_dir, points, out_dir / "sweeps" / stage, closed_loop_case, n_jobs, backend,
            force, log, code=stage_code(stage),
        )
        rom = rom_from_artefact(rom_result.artefact, cfg.control.rom_size)
        case = case_from_artefact(perturbation, rom, rom_result.artefact, cfg.control, cfg.integrator,
                                  rti_basis=_rti_basis(rom_result.artefact, cfg), sensors=cfg.sensors)
        datasets, attrs = assemble_artefact(case, controllers, records[: len(base_points)])
        attrs = {**attrs, "rom_basis": rom_basis(rom_result.artefact, cfg.control.rom_size)}
        if "rti" in controllers and cfg.control.rti_basis_size in rom_result.artefact.attrs["rom_sizes"]:
            attrs["rti_rom_basis"] = rom_basis(rom_result.artefact, cfg.control.rti_basis_size)
        if estimated:  # the main arrays are the first seed's runs; the Monte Carlo spread is added
            output_feedback_artefact(case, points, records, datasets, attrs)
        return datasets, attrs

    artefact, recomputed = run_stage(stage, out_dir / "closed_loop" / filename, provenance, compute, force, log)
    return StageResult(artefact, recomputed), computed[0]


def stage_disturbance(
    cfg: ModelConfig,
    config_path: str | Path,
    overrides: list[str],
    out_dir: Path,
    controllers: list[str],
    n_jobs: int = 2,
    backend: str | None = None,
    force: bool = False,
    log: Log = print,
) -> tuple[StageResult, int]:
    """Seed Figs. 9–10: closed-loop runs from every `control.q11_amplitudes` phugoid disturbance under each
    controller, plus the linear-system reference (``closed_loop/disturbance.h5``; per-run cache in
    ``sweeps/disturbance/``). Returns (result, number of full-order runs computed now)."""
    from vfapipe.campaigns.mpc_campaigns import disturbance_artefact, disturbance_points

    return _closed_loop_campaign(
        "disturbance", "disturbance.h5", cfg, config_path, overrides, out_dir, controllers, disturbance_points,
        disturbance_artefact, "q11_amplitudes", n_jobs, backend, force, log,
    )


def stage_stability_regions(
    cfg: ModelConfig,
    config_path: str | Path,
    overrides: list[str],
    out_dir: Path,
    controllers: list[str],
    n_jobs: int = 2,
    backend: str | None = None,
    force: bool = False,
    log: Log = print,
) -> tuple[StageResult, int]:
    """Seed Fig. 11: stability (:func:`~vfapipe.campaigns.closed_loop.is_stable`) of the closed loop over the
    (`control.M2_amplitudes_kNm` x `control.v2_amplitudes_m_s`) grid of combined initial conditions for each
    controller (``closed_loop/stability_regions.h5``; per-run cache in ``sweeps/stability_regions/``)."""
    from vfapipe.campaigns.mpc_campaigns import stability_artefact, stability_points

    def assemble(case, controllers_, records):
        from vfapipe.campaigns.validity import AeroValidity

        validity = AeroValidity.of(case.perturbation, case.control.validity_flap_deg,
                                   case.control.validity_min_speed_ratio)
        return stability_artefact(case.control, controllers_, records, case.perturbation.input_names, validity,
                                  case.perturbation.input_units)

    if not cfg.control.M2_amplitudes_kNm:
        raise ConfigError("control.M2_amplitudes_kNm", "the list is empty", "give at least one amplitude")
    return _closed_loop_campaign(
        "stability_regions", "stability_regions.h5", cfg, config_path, overrides, out_dir, controllers,
        stability_points, assemble, "v2_amplitudes_m_s", n_jobs, backend, force, log,
    )


@functools.lru_cache(maxsize=2)
def gust_case(config_path: str, overrides: tuple[str, ...], out_dir: str, rom_digest: str):
    """The gust campaign case (:class:`~vfapipe.campaigns.gust.GustCase`) rebuilt from the cached stages, once per
    process, config and ``rom.h5`` digest (handed to the sweep workers)."""
    from vfapipe.campaigns.gust import GustCase
    from vfapipe.config.loader import load_config

    cfg = load_config(config_path, list(overrides))
    _, _, perturbation, result = stage_reduce(cfg, Path(out_dir), log=lambda message: None)
    rom = rom_from_artefact(result.artefact, cfg.gusts.rom_size or cfg.control.rom_size)
    return GustCase.build(perturbation, rom, cfg.control, cfg.gusts, cfg.integrator,
                          rti_basis=_rti_basis(result.artefact, cfg), sensors=cfg.sensors)


def stage_gust(
    cfg: ModelConfig,
    config_path: str | Path,
    overrides: list[str],
    out_dir: Path,
    controllers: list[str],
    preview: bool = True,
    n_jobs: int = 2,
    backend: str | None = None,
    force: bool = False,
    log: Log = print,
) -> tuple[StageResult, int]:
    """Gust encounters of the `gusts` campaign under each controller, with and without preview
    (``closed_loop/gust.h5``, figures ``figures/gust_*.png``; per-run cache in ``sweeps/gust/``). Returns (result,
    number of runs computed now)."""
    from vfapipe.campaigns.gust import check_gusts, gust_artefact, gust_points, run_gust_points
    from vfapipe.campaigns.mpc_campaigns import check_control, check_rti
    from vfapipe.campaigns.output_feedback import (
        check_feedback_controllers,
        check_output_feedback,
        output_units,
    )
    from vfapipe.control.interface import controller_sources
    from vfapipe.io.artefacts import read_content_digest

    check_control(cfg, "q11_amplitudes")
    check_gusts(cfg.gusts, cfg.control)
    check_feedback_controllers(cfg.control, controllers)
    rom_sizes = [spec.size for spec in cfg.reduction.roms]
    if cfg.gusts.rom_size is not None and cfg.gusts.rom_size not in rom_sizes:
        raise ConfigError("gusts.rom_size", f"no ROM of size {cfg.gusts.rom_size} in reduction.roms",
                          f"use one of {rom_sizes} or add a ROM of that size (e.g. with gust_weight)")
    if "rti" in controllers:
        check_rti(cfg)
    _, _, perturbation, rom_result = stage_reduce(cfg, out_dir, force=False, log=log)
    estimated = cfg.control.feedback == "estimated"
    check_output_feedback(cfg.control, cfg.sensors, perturbation.output_names, output_units(perturbation.output_names),
                          controllers)
    provenance = Provenance.make(
        "gust",
        {"control": config_section_dict(cfg, "control"), "gusts": config_section_dict(cfg, "gusts"),
         "integrator": config_section_dict(cfg, "integrator"), "controllers": controllers, "preview": preview,
         "controller_sources": controller_sources(controllers),
         **({"sensors": config_section_dict(cfg, "sensors")} if estimated else {})},
        {"rom.h5": rom_result.artefact.path},
        stage_code("gust"),
    )
    computed = [0]

    def compute():
        from vfapipe.campaigns.output_feedback import monte_carlo_gust_points

        points = gust_points(cfg.gusts, controllers, preview)
        all_points = monte_carlo_gust_points(points, cfg.control, cfg.sensors)
        records, computed[0] = run_gust_points(config_path, overrides, out_dir, all_points,
                                               out_dir / "sweeps" / "gust", gust_case, n_jobs, backend, force, log,
                                               code=stage_code("gust"))
        case = gust_case(str(config_path), tuple(overrides), str(out_dir), read_content_digest(out_dir / "rom.h5"))
        if len(all_points) == len(points):  # full-state feedback, or only the open loop
            return gust_artefact(case, records)
        return _gust_output_feedback_artefact(case, points, all_points, records)

    artefact, recomputed = run_stage("gust", out_dir / "closed_loop" / "gust.h5", provenance, compute, force, log)
    from vfapipe.reports.gust_figures import plot_alleviation, plot_gust_histories

    figures = out_dir / "figures"
    figures.mkdir(parents=True, exist_ok=True)
    plot_gust_histories(artefact, figures / "gust_histories.png")
    plot_alleviation(artefact, figures / "gust_alleviation.png")
    return StageResult(artefact, recomputed), computed[0]


def _gust_output_feedback_artefact(case, points, all_points, records):
    """(datasets, attrs) of an estimated-feedback gust campaign: the main runs are the first noise seed's (the open
    loop its own), ``attrs["output_feedback"]`` the sensors and estimator, the observability of the sensor set and
    the Monte Carlo spread against full-state feedback (:func:`~vfapipe.campaigns.output_feedback.gust_monte_carlo_summary`)."""
    from vfapipe.campaigns.gust import alleviation_ratios, gust_artefact
    from vfapipe.campaigns.mpc_campaigns import mpc_weights
    from vfapipe.campaigns.output_feedback import (
        first_seed_records,
        gust_monte_carlo_summary,
        output_feedback_header,
    )

    p, control = case.perturbation, case.control
    summary = gust_monte_carlo_summary(all_points, records, alleviation_ratios(records))
    datasets, attrs = gust_artefact(case, first_seed_records(points, all_points, records, summary["seeds"][0]))
    weights = mpc_weights(control, p.output_names, p.input_names, p.output_set.quantities, p.input_units)
    attrs["output_feedback"] = {**output_feedback_header(p, case.rom, control, case.sensors, weights.W1, "gust"),
                                **summary}
    return datasets, attrs


def stage_turns(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """Steady climbing-turn trim library over the `turns` grid (``turns.h5``; THEORY §9.5).

    Returns (perturbation model at the level trim, library, stage result).
    """
    from vfapipe.trim.turns import (
        build_turn_library,
        check_grid,
        level_speed,
        library_datasets,
        library_from_artefact,
    )

    omegas = check_grid(cfg.turns.omega_T_rad_s, "turns.omega_T_rad_s")
    climbs = check_grid(cfg.turns.v_T_m_s, "turns.v_T_m_s")
    channels = list(cfg.turns.channels)
    if len(set(channels)) != len(channels) or any(name not in cfg.inputs for name in channels):
        raise ConfigError("turns.channels", f"need four distinct input channels, got {channels}",
                          f"use four of {list(cfg.inputs)}")
    _, _, perturbation, trim_result = perturbation_model_at_trim(cfg, out_dir, force, log)
    provenance = Provenance.make(
        "turns", config_section_dict(cfg, *TURNS_SECTIONS), {"trim.h5": trim_result.artefact.path},
        stage_code("turns"),
    )

    def compute():
        library, stats = build_turn_library(
            perturbation, omegas, climbs, list(cfg.turns.channels), cfg.trim.tolerance, cfg.trim.max_iterations, log
        )
        attrs = stats | {"channels": list(cfg.turns.channels), "input_names": list(perturbation.input_names),
                         "speed_m_s": level_speed(perturbation), "gravity_m_s2": float(cfg.flight.gravity)}
        return library_datasets(library), attrs

    artefact, recomputed = run_stage("turns", out_dir / "turns.h5", provenance, compute, force=force, log=log)
    return perturbation, library_from_artefact(artefact), StageResult(artefact, recomputed)


def stage_six_dof(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print):
    """The 6-DOF MPC's internal model (:mod:`vfapipe.control.six_dof`): the same stages with six modes, cached
    under ``<out>/six_dof/``. Returns (its perturbation model at its own trim, its quadratic ROM, stage result)."""
    from vfapipe.control.six_dof import six_dof_config

    six = six_dof_config(cfg)
    _, _, perturbation, result = stage_reduce(six, out_dir / "six_dof", force=force, log=log)
    return perturbation, rom_from_artefact(result.artefact, six.reduction.roms[0].size), result


def stage_tracking(
    cfg: ModelConfig,
    config_path: str | Path,
    overrides: list[str],
    out_dir: Path,
    points: list,
    n_jobs: int = 2,
    backend: str | None = None,
    force: bool = False,
    log: Log = print,
) -> tuple[StageResult, int]:
    """Seed Figs. 13–16: tracking flights (:class:`~vfapipe.campaigns.tracking.TrackingPoint`) of the full plant
    under the MPCs (``closed_loop/tracking.h5``; per-run cache in ``sweeps/tracking/``, resumable). Returns
    (result, number of flights computed now)."""
    import functools

    from vfapipe.campaigns.tracking import (
        POINT_PREFIX,
        check_tracking,
        flight_key,
        tracking_artefact,
        tracking_point,
    )
    from vfapipe.control.interface import controller_sources
    from vfapipe.io.artefacts import read_content_digest
    from vfapipe.trim.sweep import run_sweep

    check_tracking(cfg, points)
    _, _, perturbation, rom_result = stage_reduce(cfg, out_dir, log=log)
    _, library, turns_result = stage_turns(cfg, out_dir, log=log)
    check_tracking(cfg, points, library)
    upstream = {"rom.h5": rom_result.artefact.path, "turns.h5": turns_result.artefact.path}
    if any(point.controller == "6dof" for point in points):
        upstream["six_dof/rom.h5"] = stage_six_dof(cfg, out_dir, log=log)[2].artefact.path
    digests = [f"{POINT_PREFIX}digest_{name}={read_content_digest(path)}" for name, path in upstream.items()]
    sources = controller_sources([p.controller for p in points])  # a user controller's code
    provenance = Provenance.make(
        "track",
        {"control": config_section_dict(cfg, "control", "tracking"), "points": [p.tokens() for p in points],
         "controller_sources": sources},
        upstream,
        stage_code("track"),
    )
    computed = [0]

    def compute():
        sweep_dir = out_dir / "sweeps" / "tracking"
        point_overrides = [[*overrides, *digests, *point.tokens()] for point in points]
        keys = [flight_key(cfg, [*digests, *point.tokens(), sources.get(point.controller, "")], stage_code("track"))
                for point in points]  # what the flight depends on
        cached = [sweep_dir / f"{key}.json" for key in keys]
        if force:
            for path in cached:
                path.unlink(missing_ok=True)
        n_cached = sum(path.exists() for path in cached)
        computed[0] = len(points) - n_cached
        log(f"track: {len(points)} flights, {n_cached} cached, {computed[0]} to compute on {n_jobs} workers")
        worker = functools.partial(tracking_point, out_dir=str(out_dir), build_case=tracking_case)
        records = run_sweep(worker, config_path, point_overrides, sweep_dir, n_jobs, backend=backend, keys=keys)
        return tracking_artefact(points, records, list(perturbation.input_names), cfg.control.dt_s,
                                 list(perturbation.output_names), list(perturbation.input_units))

    artefact, recomputed = run_stage("track", out_dir / "closed_loop" / "tracking.h5", provenance, compute, force,
                                     log)
    return StageResult(artefact, recomputed), computed[0]


def tracking_case(cfg: ModelConfig, out_dir: Path, need_six_dof: bool, log: Log = lambda message: None):
    """The tracking campaign case (:class:`~vfapipe.campaigns.tracking.TrackingCase`) from the cached stages:
    reduce, the turn library and, if needed, the 6-DOF model (handed to the sweep workers)."""
    from vfapipe.campaigns.tracking import TrackingCase

    _, _, perturbation, rom_result = stage_reduce(cfg, out_dir, log=log)
    _, library, _ = stage_turns(cfg, out_dir, log=log)
    six = stage_six_dof(cfg, out_dir, log=log)[:2] if need_six_dof else None
    return TrackingCase(perturbation, rom_from_artefact(rom_result.artefact, cfg.control.rom_size), library, six, cfg)
