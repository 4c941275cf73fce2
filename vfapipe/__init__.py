"""vfapipe: nonlinear aeroelastic modelling and MPC of very flexible aircraft."""

__version__ = "0.1.0"
