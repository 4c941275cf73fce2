"""Steady-turn consistency of the MPC internal models (issue 12 study; numbers in the README).

At a library turn (state q_turn relative to level trim, inputs u_ref) the true reduced rate R f(q_turn, u_ref) is
only the heading rate (ψ3, dropped: ψ3 := 0). An internal model whose rate F(s) + S_rB u_ref at s = R q_turn is far
from zero does not have the library turn as an equilibrium, so the MPC's references (y_ref, u_ref) conflict in its
prediction. Prints max|ds/dt| of the linear ROM, the quadratic ROM and the 6-DOF quadratic model.

    PYTHONPATH=. python studies/turn_consistency.py [--out results/flying_wing]
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from vfapipe.config.loader import load_config
from vfapipe.control.six_dof import SixDofFeedback
from vfapipe.pipeline import rom_from_artefact, stage_reduce, stage_six_dof, stage_turns

REPO = Path(__file__).resolve().parents[1]


def main() -> None:
    parser = argparse.ArgumentParser()
    parser.add_argument("--out", type=Path, default=REPO / "results" / "flying_wing")
    args = parser.parse_args()
    cfg = load_config(REPO / "configs" / "flying_wing.yaml", [])
    _, _, perturbation, rom_result = stage_reduce(cfg, args.out)
    rom = rom_from_artefact(rom_result.artefact, cfg.control.rom_size)
    _, library, _ = stage_turns(cfg, args.out)
    model6, rom6, _ = stage_six_dof(cfg, args.out)
    feedback = SixDofFeedback(perturbation, model6)
    j = int(np.flatnonzero(library.v_T == 0.0)[0])
    for omega in (0.02, 0.05, 0.1):
        i = int(np.flatnonzero(np.isclose(library.omega_T, omega))[0])
        q = perturbation.from_full(library.states[i, j])
        q[perturbation.psi.start + 2] = 0.0
        u = library.u_ref[i, j]
        s, s6 = rom.R @ q, rom6.R @ feedback(q)
        linear = rom.A_r @ s + rom.B_r @ u
        quadratic = linear + rom.quadratic_matrix(s) @ s
        six = rom6.A_r @ s6 + rom6.B_r @ u + rom6.quadratic_matrix(s6) @ s6
        print(f"omega_T = {omega:.2f} rad/s: max|ds/dt| linear ROM {np.abs(linear).max():.3f}, quadratic ROM "
              f"{np.abs(quadratic).max():.3f}, 6-DOF {np.abs(six).max():.3f} (|s| = {np.abs(s).max():.2f})")


if __name__ == "__main__":
    main()
