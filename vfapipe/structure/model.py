"""The structural model stage: mesh -> FE -> normal modes -> intrinsic modes (``modes.h5``)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from vfapipe.config.schema import ModelConfig
from vfapipe.io.artefacts import Artefact, Dataset
from vfapipe.structure.fe import FEModel, assemble
from vfapipe.structure.mesh import BeamMesh, build_mesh
from vfapipe.structure.modes import IntrinsicModes, intrinsic_modes, normal_modes, total_mass_properties


@dataclass(frozen=True)
class MassProperties:
    mass: float
    centre_of_mass: np.ndarray
    inertia_cg: np.ndarray


@dataclass(frozen=True)
class StructuralModel:
    """Mesh, FE matrices and intrinsic modes of one configuration."""

    mesh: BeamMesh
    fe: FEModel
    modes: IntrinsicModes
    mass_properties: MassProperties
    fe_omega_squared: np.ndarray


def build_structural_model(cfg: ModelConfig) -> StructuralModel:
    """Run the FE modal analysis of a configuration (THEORY §2)."""
    mesh = build_mesh(cfg)
    fe = assemble(mesh)
    normal = normal_modes(mesh, fe, cfg.modes.n_modes)
    modes = intrinsic_modes(mesh, fe, normal)
    mass, cg, inertia = total_mass_properties(mesh, fe)
    return StructuralModel(mesh, fe, modes, MassProperties(mass, cg, inertia), normal.fe_omega_squared)


def modes_datasets(model: StructuralModel) -> tuple[dict[str, Dataset], dict]:
    """Datasets and attributes of ``modes.h5`` (names say what they hold; shapes in ``doc``)."""
    m, mesh = model.modes, model.mesh
    datasets = {
        "omega": Dataset(m.omega, "rad/s", "(N,) natural frequencies, ascending; rigid modes first (0)"),
        "frequencies_hz": Dataset(m.omega / (2 * np.pi), "Hz", "(N,) natural frequencies"),
        "velocity_modes": Dataset(m.velocity_modes, "sqrt(1/kg)", "(N, Nn, 6) phi1 (v; w) at nodes, node frame"),
        "momentum_modes": Dataset(m.momentum_modes, "sqrt(kg)", "(N, Nn, 6) psi1 = M phi1 at nodes, node frame"),
        "velocity_mid": Dataset(m.velocity_mid, "sqrt(1/kg)", "(N, Ne, 6) phi1 at element midpoints, element frame"),
        "force_modes": Dataset(m.force_modes, "N/sqrt(kg) s", "(N, Ne, 6) phi2 (f; m) on elements, element frame"),
        "strain_modes": Dataset(m.strain_modes, "s/sqrt(kg)", "(N, Ne, 6) psi2 (gamma; kappa), element frame"),
        "mode_shapes": Dataset(m.shapes, "sqrt(1/kg)", "(N, Nn, 6) FE displacement/rotation, body axes"),
        "fe_omega_squared": Dataset(model.fe_omega_squared, "rad^2/s^2", "raw FE eigenvalues"),
        "mesh/node_xyz": Dataset(mesh.node_xyz, "m", "(Nn, 3) undeformed node positions, body axes"),
        "mesh/parent": Dataset(mesh.parent, "", "(Ne,) start node of each element"),
        "mesh/child": Dataset(mesh.child, "", "(Ne,) end node of each element"),
        "mesh/length": Dataset(mesh.length, "m", "(Ne,) element lengths"),
        "mesh/elem_frame": Dataset(mesh.elem_frame, "", "(Ne, 3, 3) element frames (columns = local axes)"),
        "mesh/node_frame": Dataset(mesh.node_frame, "", "(Nn, 3, 3) node frames"),
        "mass/inertia_cg": Dataset(model.mass_properties.inertia_cg, "kg m^2", "(3, 3) about the CG, body axes"),
        "mass/centre_of_mass": Dataset(model.mass_properties.centre_of_mass, "m", "(3,) body axes"),
    }
    attrs = {
        "n_modes": int(m.n_modes),
        "n_rigid": int(m.n_rigid),
        "mass_kg": float(model.mass_properties.mass),
        "node_names": {k: int(v) for k, v in mesh.node_names.items()},
    }
    return datasets, attrs


def modes_from_artefact(art: Artefact) -> IntrinsicModes:
    """Intrinsic modes read back from ``modes.h5``."""
    d = art.datasets
    return IntrinsicModes(
        omega=d["omega"],
        n_rigid=int(art.attrs["n_rigid"]),
        velocity_modes=d["velocity_modes"],
        momentum_modes=d["momentum_modes"],
        velocity_mid=d["velocity_mid"],
        force_modes=d["force_modes"],
        strain_modes=d["strain_modes"],
        shapes=d["mode_shapes"],
    )


def summary(model: StructuralModel) -> Mapping:
    """Key figures of the modal model (for the CLI)."""
    m = model.modes
    return {
        "n_modes": int(m.n_modes),
        "n_rigid": int(m.n_rigid),
        "n_nodes": int(model.mesh.n_nodes),
        "n_elements": int(model.mesh.n_elements),
        "frequencies_hz": (m.omega / (2 * np.pi)).tolist(),
        "mass_kg": float(model.mass_properties.mass),
        "center_of_mass_m": model.mass_properties.centre_of_mass.tolist(),
        "inertia_cg_kgm2": model.mass_properties.inertia_cg.tolist(),
    }
