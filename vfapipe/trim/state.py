"""The trim (reference) state shared by stability, reduction and control (seed Section III.A)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class TrimState:
    """An equilibrium of the full-order aeroelastic model.

    state   (n,) full aeroelastic state [q1 | q2 | quat | r0 | lambda] at trim (quat gives T0e);
    flaps   (n_flaps,) flap deflections [rad] (TE down > 0), order of ``AeroelasticSystem.flap_names``;
    thrust  (n_engines,) thrust per engine [N], order of ``AeroelasticSystem.engines.names``;
    pitch   trim pitch angle theta [rad] (T0e = R1(theta), nose up > 0);
    residual  max |dy/dt| at the state (all derivatives except the forward flight) [SI].
    """

    state: np.ndarray
    flaps: np.ndarray
    thrust: np.ndarray
    pitch: float
    residual: float
