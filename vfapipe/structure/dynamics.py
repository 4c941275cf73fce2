"""Geometrically-nonlinear modal structural dynamics (seed eqs. (2)–(8), (10); THEORY §2.5, §3).

State vector (one flat array, blocks in this order):
    q1     (N)      velocity-mode amplitudes            [sqrt(kg) m/s]
    q2     (N_el)   force-mode amplitudes (elastic)     [sqrt(kg) m/s]
    quat   (4)      reference-node orientation T0 (free structures only), scalar first
    r0     (3)      reference-node position, inertial axes (free structures only) [m]

Right-hand side, all evaluated in nodal space (cost ~ N x nodes):
    dq1 = omega q2 - Gamma1 q1 q1 - Gamma2 q2 q2 + eta_g + eta_dead + eta_follower (+ eta_external)
    dq2 = -omega q1 + Gamma2_jik q1_j q2_k
    dT0 = T0 skew(w0),  dr0 = T0 v0                                              (eq. (4))
Gravity (eq. (5)) and dead loads need the deformed frames T_n = T0 F_n(q2) obtained by strain
integration of psi2 q2 (eqs. (6)–(8)).  For a clamped structure T0 = I and r0 = X_root.

Inertial axes coincide with the body axes of the undeformed configuration at T0 = I
(x starboard, y forward, z up); gravity acts along -z.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from vfapipe.config.schema import ModelConfig
from vfapipe.structure.couplings import ModalBasis, linear_terms, nonlinear_terms
from vfapipe.structure.kinematics import BeamShape, TreeTopology, integrate_shape, tree_topology
from vfapipe.structure.mesh import BeamMesh
from vfapipe.structure.modes import IntrinsicModes
from vfapipe.structure.rotations import quat_normalise, quat_rate, quat_to_matrix


@dataclass(frozen=True)
class PointLoads:
    """Static point loads: ``dead`` in inertial axes, ``follower`` in the local node frame.

    node (L,) int; force, moment (L, 3); follower (L,) bool.
    """

    node: np.ndarray
    force: np.ndarray
    moment: np.ndarray
    follower: np.ndarray

    @classmethod
    def empty(cls) -> PointLoads:
        return cls(np.zeros(0, int), np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, bool))

    @classmethod
    def from_config(cls, cfg: ModelConfig, mesh: BeamMesh) -> PointLoads:
        active = [ld for ld in cfg.loads if any(ld.force_N) or any(ld.moment_Nm)]  # zero loads cost nothing
        if not active:
            return cls.empty()
        return cls(
            node=np.array([mesh.node_names[ld.node] for ld in active], int),
            force=np.array([ld.force_N for ld in active], float),
            moment=np.array([ld.moment_Nm for ld in active], float),
            follower=np.array([ld.kind == "follower" for ld in active], bool),
        )

    def scaled(self, factor: float) -> PointLoads:
        return PointLoads(self.node, factor * self.force, factor * self.moment, self.follower)


@dataclass(frozen=True)
class StateLayout:
    """Slices of the blocks of the flat state vector."""

    n_modes: int
    n_elastic: int
    free: bool

    @property
    def q1(self) -> slice:
        return slice(0, self.n_modes)

    @property
    def q2(self) -> slice:
        return slice(self.n_modes, self.n_modes + self.n_elastic)

    @property
    def quat(self) -> slice:
        start = self.n_modes + self.n_elastic
        return slice(start, start + 4 if self.free else start)

    @property
    def r0(self) -> slice:
        start = self.quat.stop
        return slice(start, start + 3 if self.free else start)

    @property
    def size(self) -> int:
        return self.r0.stop


@dataclass(frozen=True)
class StructuralSystem:
    """Everything the structural right-hand side needs, as arrays (built once)."""

    basis: ModalBasis
    topology: TreeTopology
    layout: StateLayout
    gravity_vector: np.ndarray  # (3,) inertial [m/s^2]
    momentum_translational: np.ndarray  # (N, Nn*3) translational part of psi1 (for eq. (5))
    root_position: np.ndarray  # (3,)
    loads: PointLoads = field(default_factory=PointLoads.empty)

    @property
    def free(self) -> bool:
        return self.layout.free

    # ------------------------------------------------------------------ state helpers
    def split(self, y: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(q1, q2, T0, r0) from a state vector."""
        lay = self.layout
        if self.free:
            t0 = quat_to_matrix(quat_normalise(y[lay.quat]))
            r0 = y[lay.r0]
        else:
            t0, r0 = np.eye(3), self.root_position
        return y[lay.q1], y[lay.q2], t0, r0

    def initial_state(self, q1=None, q2=None, quat=None, r0=None) -> np.ndarray:
        lay = self.layout
        y = np.zeros(lay.size)
        if q1 is not None:
            y[lay.q1] = q1
        if q2 is not None:
            y[lay.q2] = q2
        if self.free:
            y[lay.quat] = [1.0, 0.0, 0.0, 0.0] if quat is None else quat
            y[lay.r0] = self.root_position if r0 is None else r0
        return y

    def shape(self, q2: np.ndarray, t0: np.ndarray, r0: np.ndarray) -> BeamShape:
        """Deformed node frames (Nn,3,3) and positions (Nn,3) by strain integration (eqs. (6)–(8))."""
        return integrate_shape(self.topology, self.basis.strains(q2), t0, r0)

    # ------------------------------------------------------------------ loads
    def gravity_forces(self, node_frames: np.ndarray) -> np.ndarray:
        """eta_g (N,) = sum_n psi1_n . (T_n^T g; 0) (eq. (5), THEORY §3.3)."""
        g_local = np.einsum("nji,j->ni", node_frames, self.gravity_vector)
        return self.momentum_translational @ g_local.reshape(-1)

    def point_load_forces(self, node_frames: np.ndarray, loads: PointLoads | None = None) -> np.ndarray:
        """Dead (rotated into the deformed node frame) and follower point loads (eq. (10))."""
        loads = self.loads if loads is None else loads
        if loads.node.size == 0:
            return np.zeros(self.basis.n_modes)
        frames = node_frames[loads.node]
        dead = ~loads.follower[:, None]
        force = np.where(dead, np.einsum("lji,lj->li", frames, loads.force), loads.force)
        moment = np.where(dead, np.einsum("lji,lj->li", frames, loads.moment), loads.moment)
        phi = self.basis.velocity.reshape(self.basis.n_modes, -1, 6)[:, loads.node]  # (N, L, 6)
        return np.einsum("mli,li->m", phi[..., :3], force) + np.einsum("mli,li->m", phi[..., 3:], moment)

    # ------------------------------------------------------------------ right-hand side
    def rhs(
        self,
        y: np.ndarray,
        load_factor: float = 1.0,
        external: Callable[[np.ndarray, np.ndarray, BeamShape], np.ndarray] | None = None,
    ) -> np.ndarray:
        """dy/dt of the unforced-plus-static-loads structure (seed eq. (2) and (4))."""
        q1, q2, t0, r0 = self.split(y)
        lin1, lin2 = linear_terms(self.basis, q1, q2)
        nl1, nl2 = nonlinear_terms(self.basis, q1, q2)
        dq1 = lin1 + nl1
        need_shape = load_factor != 0.0 and (
            np.any(self.gravity_vector != 0.0) or (self.loads.node.size and not self.loads.follower.all())
        )
        shape = self.shape(q2, t0, r0) if (need_shape or external is not None) else None
        if load_factor != 0.0:
            frames = shape.frames if shape is not None else None
            if np.any(self.gravity_vector != 0.0):
                dq1 += load_factor * self.gravity_forces(frames)
            if self.loads.node.size:
                dq1 += load_factor * self.point_load_forces(
                    frames if frames is not None else np.repeat(np.eye(3)[None], self.topology.n_nodes, 0)
                )
        if external is not None:
            dq1 += external(q1, q2, shape)
        out = np.empty_like(y)
        lay = self.layout
        out[lay.q1] = dq1
        out[lay.q2] = lin2 + nl2
        if self.free:
            x0 = self.basis.nodal_velocities(q1)[0]  # node-0 frame = body axes
            out[lay.quat] = quat_rate(y[lay.quat], x0[3:])
            out[lay.r0] = t0 @ x0[:3]
        return out

    def jacobian(self, y: np.ndarray, load_factor: float = 1.0) -> np.ndarray:
        """∂rhs/∂y (n, n) of :meth:`rhs` (no external load), closed form (:mod:`vfapipe.structure.jacobians`)."""
        from vfapipe.structure.jacobians import structural_jacobian

        return structural_jacobian(self, y, load_factor)

    # ------------------------------------------------------------------ invariants
    def energy(self, y: np.ndarray) -> float:
        """Kinetic + strain energy 1/2 (|q1|^2 + |q2|^2) [J] (THEORY §2.4)."""
        q1, q2 = y[self.layout.q1], y[self.layout.q2]
        return 0.5 * float(q1 @ q1 + q2 @ q2)

    def nodal_displacements(self, y: np.ndarray, undeformed_xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(positions - undeformed positions (Nn,3), deformed node frames (Nn,3,3)) in inertial axes."""
        _, q2, t0, r0 = self.split(y)
        shape = self.shape(q2, t0, r0)
        return shape.positions - undeformed_xyz, shape.frames


def build_structural_system(
    mesh: BeamMesh, modes: IntrinsicModes, gravity: float = 0.0, loads: PointLoads | None = None
) -> StructuralSystem:
    """Assemble the arrays of the structural right-hand side."""
    basis = ModalBasis.from_modes(modes, mesh.length)
    topology = tree_topology(mesh.parent, mesh.child, mesh.length, mesh.elem_frame, mesh.node_frame)
    layout = StateLayout(modes.n_modes, modes.n_elastic, free=not mesh.clamped)
    return StructuralSystem(
        basis=basis,
        topology=topology,
        layout=layout,
        gravity_vector=np.array([0.0, 0.0, -gravity]),
        momentum_translational=np.ascontiguousarray(modes.momentum_modes[..., :3].reshape(modes.n_modes, -1)),
        root_position=mesh.node_xyz[0].copy(),
        loads=loads if loads is not None else PointLoads.empty(),
    )
