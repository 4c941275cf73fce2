"""Tests of the Theodorsen/Wagner functions (vfapipe.aero.unsteady; THEORY §4.3).

Reference values: tests/references/unsteady_aero_functions.yaml (theodorsen_table,
jones_C_approximation_table, wagner_function), trust 'computed_here_exact'; textbook spot checks
k = 0.1: F = 0.8319, G = −0.1723 and k = 0.5: F = 0.5979, G = −0.1507 (Bisplinghoff, Ashley & Halfman tables).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.integrate import quad

from vfapipe.aero.unsteady import (
    JONES_WAGNER,
    jones_theodorsen,
    theodorsen,
    wagner_exact,
    wagner_jones,
)

# unsteady_aero_functions.yaml: theodorsen_table / jones_C_approximation_table (same k grid)
TABLE_K = np.array([0.01, 0.02, 0.05, 0.1, 0.15, 0.2, 0.25, 0.3, 0.4, 0.5, 0.6, 0.8, 1.0, 1.5, 2.0, 5.0, 10.0])
THEODORSEN_F = np.array([0.982422, 0.963725, 0.909009, 0.831924, 0.772795, 0.72758, 0.692553, 0.664971,
                         0.624976, 0.597936, 0.578802, 0.554147, 0.539435, 0.521013, 0.512955, 0.502397,
                         0.500618])
THEODORSEN_G = np.array([-0.045652, -0.075208, -0.130644, -0.172302, -0.186456, -0.188624, -0.185248,
                         -0.179319, -0.164984, -0.15071, -0.137785, -0.116502, -0.100273, -0.073564,
                         -0.057691, -0.024599, -0.012447])
JONES_F = np.array([0.992025, 0.9718, 0.900688, 0.8298, 0.781903, 0.740043, 0.702995, 0.67121, 0.622708,
                    0.590032, 0.567943, 0.541833, 0.528001, 0.513036, 0.507457, 0.501215, 0.500305])
JONES_G = np.array([-0.045747, -0.083018, -0.136459, -0.162698, -0.179833, -0.190306, -0.193821, -0.191962,
                    -0.179329, -0.162686, -0.146441, -0.119491, -0.099694, -0.069423, -0.052896, -0.021529,
                    -0.010792])
# unsteady_aero_functions.yaml: wagner_function (5 significant digits)
WAGNER_S = np.array([0.5, 1, 2, 3, 4, 5, 6, 8, 10, 15, 20, 30, 50, 100])
WAGNER_EXACT = np.array([0.55566, 0.60061, 0.66929, 0.71956, 0.75797, 0.7882, 0.81255, 0.84913, 0.87504,
                         0.91478, 0.93665, 0.95916, 0.97676, 0.98906])
WAGNER_RT_JONES = np.array([0.55037, 0.59417, 0.6655, 0.71985, 0.76156, 0.79383, 0.81904, 0.85495, 0.87864,
                            0.9129, 0.93275, 0.95782, 0.98304, 0.99826])
TABLE_ROUNDING = 5e-6  # half a unit in the last tabulated digit


def test_jones_constants_are_rt_jones() -> None:
    """(A1, b1, A2, b2) = (0.165, 0.0455, 0.335, 0.3) (YAML RT_jones_wagner_approximation; SHARPy, Aeroelasticity.jl)."""
    assert JONES_WAGNER == (0.165, 0.0455, 0.335, 0.3)


def test_theodorsen_matches_table() -> None:
    c = theodorsen(TABLE_K)
    np.testing.assert_allclose(c.real, THEODORSEN_F, rtol=0, atol=1e-5)
    np.testing.assert_allclose(c.imag, THEODORSEN_G, rtol=0, atol=1e-5)


def test_theodorsen_textbook_spot_values_and_limits() -> None:
    c = theodorsen([0.1, 0.5])
    np.testing.assert_allclose(c.real, [0.8319, 0.5979], atol=5e-5)
    np.testing.assert_allclose(c.imag, [-0.1723, -0.1507], atol=5e-5)
    assert theodorsen(0.0) == 1.0  # quasi-steady limit
    assert abs(theodorsen(1e4) - 0.5) < 1e-4  # impulsive limit C(∞) = 1/2 = φ(0)
    np.testing.assert_allclose(theodorsen(-TABLE_K), np.conj(theodorsen(TABLE_K)), rtol=1e-15)


def test_jones_theodorsen_matches_table_and_formula() -> None:
    c = jones_theodorsen(TABLE_K)
    np.testing.assert_allclose(c.real, JONES_F, rtol=0, atol=1e-6)
    np.testing.assert_allclose(c.imag, JONES_G, rtol=0, atol=1e-6)
    ik = 1j * 0.37
    assert abs(jones_theodorsen(0.37) - (1 - 0.165 * ik / (ik + 0.0455) - 0.335 * ik / (ik + 0.3))) < 1e-15
    # the approximation is within 0.015 of the exact C(k) on the table (|ΔC| max 0.0145 at k = 0.4)
    assert np.max(np.abs(jones_theodorsen(TABLE_K) - theodorsen(TABLE_K))) < 0.015


def test_jones_theodorsen_is_fourier_transform_of_wagner_jones() -> None:
    """C(k) = 1 − ik ∫₀^∞ (1 − φ(s)) e^{−iks} ds links the indicial and the harmonic response."""
    for k in (0.05, 0.3, 2.0):
        cos_part, _ = quad(lambda s: 1.0 - wagner_jones(s), 0.0, np.inf, weight="cos", wvar=k)
        sin_part, _ = quad(lambda s: 1.0 - wagner_jones(s), 0.0, np.inf, weight="sin", wvar=k)
        transform = 1.0 - 1j * k * (cos_part - 1j * sin_part)
        assert abs(transform - jones_theodorsen(k)) < 1e-9


def test_wagner_jones_matches_table_and_limits() -> None:
    np.testing.assert_allclose(wagner_jones(WAGNER_S), WAGNER_RT_JONES, rtol=0, atol=TABLE_ROUNDING)
    assert wagner_jones(0.0) == pytest.approx(0.5, abs=1e-15)
    assert wagner_jones(1e4) == pytest.approx(1.0, abs=1e-15)
    assert wagner_jones(-1.0) == 0.0  # causal


def test_wagner_exact_matches_table() -> None:
    np.testing.assert_allclose(wagner_exact(WAGNER_S), WAGNER_EXACT, rtol=0, atol=1e-5)
    assert wagner_exact(0.0) == 0.5  # φ(0⁺) = C(∞) = 1/2
    assert wagner_exact(1e-3) == pytest.approx(0.5, abs=2e-4)  # continuous start (φ ≈ 1/2 + s/8)


def test_wagner_exact_cosine_form_equals_sine_form() -> None:
    """φ(s) = (2/π) ∫₀^∞ F(k)/k sin(ks) dk is an independent route to the same function (s > 0)."""
    for s in (1.0, 7.0, 40.0):
        def f_over_k(k: float) -> float:
            return float(theodorsen(k).real) / k

        head, _ = quad(lambda k, s=s: f_over_k(k) * np.sin(k * s), 0.0, 2 * np.pi / s, limit=400)
        tail, _ = quad(f_over_k, 2 * np.pi / s, np.inf, weight="sin", wvar=s, limlst=200)
        assert wagner_exact(s) == pytest.approx(2.0 / np.pi * (head + tail), abs=1e-7)


def test_jones_approximation_within_one_percent_of_exact_wagner() -> None:
    s = np.concatenate([np.linspace(0.0, 20.0, 41), np.linspace(25.0, 200.0, 8)])
    error = np.abs(wagner_jones(s) - wagner_exact(s))
    assert error.max() < 0.01
    # and the tabulated exact values differ from the tabulated Jones values by at most 0.0092 (YAML)
    assert np.max(np.abs(WAGNER_RT_JONES - WAGNER_EXACT)) < 0.0092 + 2 * TABLE_ROUNDING
