"""A 2-DOF pitch-plunge typical section written with springs (issue 9, item 7).

Structure: the clamped root ("ground") -> a spring segment (plunge k_h along e3, pitch k_a about e1, the other
four directions 100x stiffer) -> the section node carrying the lumped mass (CG x_a b aft of the elastic
axis) -> two rigid, massless 0.5 m lifting segments (left and right, 1 m span in all, symmetric so that
the lift makes no rolling moment).

Parameters: the classical typical section of Hodges & Pierce, "Introduction to Structural Dynamics and
Aeroelasticity", 2nd ed., Cambridge University Press 2011, Section 5.5 (a = -1/5, e = -1/10 so x_theta = 0.1,
mu = 20, r^2 = 6/25, sigma = omega_h/omega_theta = 2/5; values recalled, used as parameters only), here with
b = 0.5 m, rho = 1.225 kg/m^3, omega_theta = 50 rad/s.

Independent reference: the same strip model (Jones 2-state lag, velocity-level non-circulatory terms and
apparent mass; THEORY §4.3-4.4) written directly as the 2-DOF equations in (h, alpha) below, flutter speed by
root finding on the largest real part of its 6 x 6 state matrix; the vfapipe result must agree to 0.5 %.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg
import scipy.optimize
import yaml

from tests.test_cli import run
from vfapipe.aero.unsteady import jones_coefficients

RHO, B = 1.225, 0.5
A_H, X_THETA, MU, R2, SIGMA, OMEGA_THETA = -0.2, 0.1, 20.0, 6.0 / 25.0, 0.4, 50.0
MASS = MU * np.pi * RHO * B**2  # per unit span; the span is 1 m
I_EA = R2 * MASS * B**2  # pitch inertia about the elastic axis
K_ALPHA = I_EA * OMEGA_THETA**2
K_H = MASS * (SIGMA * OMEGA_THETA) ** 2
X_EA = 0.5 * (1.0 + A_H)  # elastic axis as a chord fraction from the leading edge (0.4)
D_CG = X_THETA * B  # CG aft of the elastic axis [m]


def typical_section_config() -> dict:
    aero = {"chord": 2 * B, "elastic_axis": X_EA, "aerodynamic_centre": 0.25, "cl_alpha": 2 * np.pi}
    light = {"mass_per_length": 0.0, "EA": 1.0, "GA2": 1.0, "GA3": 1.0, "GJ": 1.0, "EI2": 1.0, "EI3": 1.0}
    stiff_t, stiff_r = 100.0 * K_H, 100.0 * K_ALPHA
    return {
        "name": "typical_section",
        "structure": {
            "root": {"name": "ground", "position": [0.0, 0.0, 0.0]},
            "boundary": {"kind": "clamped", "node": "ground"},
            "sections": {"light": light},
            "segments": [
                {"name": "mount", "start": "ground", "direction": [1.0, 0.0, 0.0], "length": 0.01,
                 "n_elements": 1, "end_name": "section",
                 "spring": {"translational_N_m": [stiff_t, stiff_t, K_H],
                            "rotational_Nm_rad": [K_ALPHA, stiff_r, stiff_r]}},
                {"name": "right", "start": "section", "direction": [1.0, 0.0, 0.0], "length": 0.5,
                 "n_elements": 1, "section": "light", "rigid": True, "aero": aero},
                {"name": "left", "start": "section", "direction": [-1.0, 0.0, 0.0], "length": 0.5,
                 "n_elements": 1, "section": "light", "rigid": True, "aero": aero},
            ],
        },
        "masses": {"section": {"node": "section", "mass_kg": float(MASS), "offset_m": [0.0, -D_CG, 0.0],
                               "inertia_kgm2": [float(I_EA - MASS * D_CG**2), 0.1 * MASS, 0.1 * MASS]}},
        "aerodynamics": {"noncirculatory": True, "apparent_mass": True, "model": "jones"},
        "flight": {"speed": 10.0, "air_density": RHO, "gravity": 0.0},
        "modes": {"n_modes": 6},
    }


def state_matrix_2dof(speed: float) -> np.ndarray:
    """x = (h, alpha, h', alpha', lam1, lam2): h plunge up, alpha pitch nose up (per unit span).

    Upwash at 3/4 chord w = V alpha - h' + d34 alpha'; w_eff = (1 - A1 - A2) w + (V/b) sum A_k b_k lam_k;
    lam_k' = w - b_k (V/b) lam_k. Lift up L = 1/2 rho c cl_a V w_eff (aerodynamic centre) + pi rho b^2 V alpha'
    (mid-chord); moment about the EA (nose up) M = (x_ea - x_ac) c L_c + (x_ea - 1/2) c L_nc
    - (pi/2) rho b^3 V alpha'; apparent mass pi rho b^2 g g^T + (pi/8) rho b^4 on alpha, g = (1, (x_ea - 1/2) c).
    """
    amp, beta = jones_coefficients()
    c = 2 * B
    d34, e_ac, e_mid = (0.75 - X_EA) * c, (X_EA - 0.25) * c, (X_EA - 0.5) * c
    structural_mass = np.array([[MASS, -MASS * D_CG], [-MASS * D_CG, I_EA]])
    g = np.array([1.0, e_mid])
    apparent = np.pi * RHO * B**2 * np.outer(g, g) + np.diag([0.0, np.pi / 8 * RHO * B**4])
    # w = W . (h, alpha, h', alpha');  w_eff = (1 - sum A) w + Lk . lam
    w_row = np.array([0.0, speed, -1.0, d34])
    lam_row = speed / B * amp * beta
    lift_coeff = 0.5 * RHO * c * 2 * np.pi * speed
    # generalised aero forces (L, M) = Fx . x + Fl . lam
    f_x = np.outer([1.0, e_ac], lift_coeff * (1 - amp.sum()) * w_row)
    f_x[:, 3] += np.array([1.0, e_mid]) * np.pi * RHO * B**2 * speed
    f_x[1, 3] += -0.5 * np.pi * RHO * B**3 * speed
    f_l = np.outer([1.0, e_ac], lift_coeff * lam_row)
    m_inv = np.linalg.inv(structural_mass + apparent)
    a = np.zeros((6, 6))
    a[0:2, 2:4] = np.eye(2)
    a[2:4, 0:4] = m_inv @ (f_x - np.hstack([np.diag([K_H, K_ALPHA]), np.zeros((2, 2))]))
    a[2:4, 4:6] = m_inv @ f_l
    a[4:6, 0:4] = np.outer(np.ones(2), w_row)
    a[4:6, 4:6] = -np.diag(beta * speed / B)
    return a


def _critical_root(v: float) -> complex:
    lam = scipy.linalg.eigvals(state_matrix_2dof(v))
    oscillatory = lam[np.abs(lam.imag) > 1e-6]
    return oscillatory[np.argmax(oscillatory.real)]


def flutter_2dof() -> tuple[float, float]:
    """(flutter speed [m/s], frequency [rad/s]) of the 2-DOF equations."""
    speeds = np.arange(5.0, 120.0, 1.0)
    g = np.array([_critical_root(v).real for v in speeds])
    k = int(np.flatnonzero(g > 0)[0])
    speed = scipy.optimize.brentq(lambda v: _critical_root(v).real, speeds[k - 1], speeds[k], xtol=1e-8)
    return speed, abs(_critical_root(speed).imag)


def test_in_vacuo_frequencies_of_the_spring_mounted_section(tmp_path):
    path = tmp_path / "ts.yaml"
    path.write_text(yaml.safe_dump(typical_section_config()))
    code, out, stderr = run("build-model", "--config", str(path), "--out", str(tmp_path / "o"), "--json")
    assert code == 0, stderr
    # coupled plunge-pitch frequencies of [[m, -m d], [-m d, I]] with diag(k_h, k_a)
    w2 = scipy.linalg.eigvalsh(np.diag([K_H, K_ALPHA]), np.array([[MASS, -MASS * D_CG], [-MASS * D_CG, I_EA]]))
    np.testing.assert_allclose(np.array(out["frequencies_hz"][:2]) * 2 * np.pi, np.sqrt(w2), rtol=1e-4)


def test_typical_section_flutter_matches_the_independent_2dof_solution(tmp_path):
    reference, frequency = flutter_2dof()  # 54.259 m/s (U/(b omega_theta) = 2.170), 32.22 rad/s
    path = tmp_path / "ts.yaml"
    path.write_text(yaml.safe_dump(typical_section_config()))
    code, out, stderr = run("stability", "--config", str(path), "--out", str(tmp_path / "o"), "--json",
                            "--sweep", f"speed={0.5 * reference:.3f}:{1.5 * reference:.3f}:{0.05 * reference:.4f}")
    assert code == 0, stderr
    assert out["flutter_bracket"] is None
    # issue: 0.5 %; measured 8e-7 (the spring segment's bending terms are O(l^2 k_t / k_r) ~ 1e-8)
    assert out["flutter_speed_m_s"] == pytest.approx(reference, rel=1e-4)
    assert out["flutter_frequency_rad_s"] == pytest.approx(frequency, rel=1e-4)
