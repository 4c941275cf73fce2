"""Staged, cached pipeline: each stage writes one HDF5 artefact under the case directory.

    build-model  -> modes.h5      (config sections: structure, masses, modes)
    assemble     -> intrinsic.h5  (modes.h5)

A stage is reused only if its config section, the digests of its upstream artefacts and
the code version match the provenance stored in the artefact (see :mod:`vfapipe.io.artefacts`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vfapipe.config.loader import config_section_dict
from vfapipe.config.schema import ModelConfig
from vfapipe.io.artefacts import Artefact, Dataset, Provenance, run_stage
from vfapipe.structure import couplings
from vfapipe.structure.fe import assemble
from vfapipe.structure.mesh import build_mesh
from vfapipe.structure.model import (
    MassProperties,
    StructuralModel,
    build_structural_model,
    modes_datasets,
    modes_from_artefact,
)
from vfapipe.structure.modes import total_mass_properties

Log = Callable[[str], None]

MODES_SECTIONS = ("structure", "masses", "modes")


@dataclass(frozen=True)
class StageResult:
    artefact: Artefact
    recomputed: bool


def case_directory(cfg: ModelConfig, out: str | Path | None) -> Path:
    """Default ``results/<case name>/``."""
    return Path(out) if out is not None else Path("results") / cfg.name


def stage_modes(cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print) -> tuple[StructuralModel, StageResult]:
    """FE normal modes -> intrinsic modes, cached in ``modes.h5``."""
    path = out_dir / "modes.h5"
    provenance = Provenance.make("build-model", config_section_dict(cfg, *MODES_SECTIONS), {})
    built: list[StructuralModel] = []

    def compute():
        model = build_structural_model(cfg)
        built.append(model)
        return modes_datasets(model)

    artefact, recomputed = run_stage("build-model", path, provenance, compute, force=force, log=log)
    if built:
        return built[0], StageResult(artefact, recomputed)
    mesh = build_mesh(cfg)
    fe = assemble(mesh)
    mass, cg, inertia = total_mass_properties(mesh, fe)
    model = StructuralModel(
        mesh=mesh,
        fe=fe,
        modes=modes_from_artefact(artefact),
        mass_properties=MassProperties(mass, cg, inertia),
        fe_omega_squared=artefact["fe_omega_squared"],
    )
    return model, StageResult(artefact, recomputed)


def stage_intrinsic(
    cfg: ModelConfig, out_dir: Path, force: bool = False, log: Log = print
) -> tuple[StructuralModel, dict[str, np.ndarray], StageResult]:
    """Dense coupling tensors Gamma1, Gamma2 (eq. (2)), cached in ``intrinsic.h5``."""
    model, modes_result = stage_modes(cfg, out_dir, force=force, log=log)
    path = out_dir / "intrinsic.h5"
    provenance = Provenance.make("assemble", {}, {"modes.h5": modes_result.artefact.path})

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
