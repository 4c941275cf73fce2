"""The controller interface shared by every closed-loop campaign (`vfa disturbance`, `vfa sweep-stability`,
`vfa track`) and by :func:`~vfapipe.campaigns.closed_loop.closed_loop` called from Python.

A controller is any object with

* ``reset(context)`` — called once before a run with the :class:`ControllerContext` (the case: plant model at
  trim, its ROM, the full linear model, Δt, horizon, channels, outputs, bounds, weights);
* ``step(x, t, reference=None) -> u`` — called at every control instant t_k = kΔt with the feedback ``x`` and
  returning the input increments u (n_u,) w.r.t. trim (units of the `inputs` channels: rad, N per engine),
  held over [t_k, t_k + Δt) (ZOH). ``x`` is the perturbation state q (N_q,) of
  :class:`~vfapipe.trim.perturbation.PerturbationModel` when the controller's ``feedback`` attribute is
  "state" (the default when absent), or the configured outputs y = S_C q (n_y,) when it is "outputs".
  ``reference`` (:class:`Reference`) is the tracking reference (None when regulating to trim);

and optionally, for diagnostics, ``name`` (str), ``last_plan`` ((H, n_u) planned inputs), ``last_prediction``
((H, n_y) predicted outputs) and ``bounds_active`` (bool: the input bounds changed this step's command).

User controllers are selected as ``module:factory`` (``control.controllers`` or ``--controllers``), where
``factory()`` returns such an object; the module is imported from the installed packages or the current
directory. docs/guides/controllers.md has a worked example (examples/lqr_controller.py).
"""

from __future__ import annotations

import hashlib
import importlib
import importlib.util
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any, Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

from vfapipe.config.errors import ConfigError

if TYPE_CHECKING:
    from vfapipe.control.constraints import InputBounds
    from vfapipe.control.mpc import MPCWeights
    from vfapipe.rom.quadratic import QuadraticROM
    from vfapipe.trim.perturbation import PerturbationModel

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Reference:
    """Tracking reference at one control instant: outputs ``y`` (n_y,) and inputs ``u`` (n_u,) of the reference
    steady turn (increments w.r.t. level trim) and the guidance command ``omega_T`` [rad/s], ``v_T`` [m/s]."""

    y: FloatArray
    u: FloatArray
    omega_T: float = 0.0
    v_T: float = 0.0


@dataclass(frozen=True, eq=False)
class ControllerContext:
    """The case a controller runs on (handed to ``reset``).

    ``perturbation``: the plant model at trim (exact RHS, ``outputs_matrix()``, channel mixing); ``rom``: the
    case's quadratic ROM (``A_r``, ``B_r``, ``C_r``, projection ``R`` with s = R q); ``S_A`` (N_q, N_q),
    ``S_B`` (N_q, n_u), ``S_C`` (n_y, N_q): the full linear model at trim (eq. (13)-(14)); ``dt`` [s]: control
    interval; ``horizon``: MPC horizon H; ``input_names``, ``output_names``; ``weights``: the configured MPC
    weights (None if not given); ``bounds``: input saturation / rate limits per interval (None: unbounded);
    ``campaign``: "disturbance" or "tracking"; ``options``: campaign internals used by the built-in controllers.
    """

    perturbation: PerturbationModel
    rom: QuadraticROM | None
    S_A: FloatArray
    S_B: FloatArray
    S_C: FloatArray
    dt: float
    horizon: int
    input_names: list[str]
    output_names: list[str]
    weights: MPCWeights | None = None
    bounds: InputBounds | None = None
    campaign: str = "disturbance"
    options: dict[str, Any] = field(default_factory=dict)

    @property
    def n_inputs(self) -> int:
        return len(self.input_names)

    @property
    def n_outputs(self) -> int:
        return len(self.output_names)


@runtime_checkable
class Controller(Protocol):
    """What a closed-loop runner needs of a controller (module docstring)."""

    def reset(self, context: ControllerContext) -> None: ...

    def step(self, x: FloatArray, t: float, reference: Reference | None = None) -> FloatArray: ...


ControllerFactory = Callable[[], Controller]


def is_user_controller(name: str) -> bool:
    """A ``module:factory`` entry (else a built-in name)."""
    return ":" in name


def load_factory(spec: str, field_name: str = "--controllers") -> ControllerFactory:
    """The factory of a ``module:factory`` entry (module imported from the installed packages or the current
    directory); ConfigError naming ``field_name`` if it cannot be imported or is not callable."""
    module_name, _, attribute = spec.partition(":")
    if not module_name or not attribute:
        raise ConfigError(field_name, f"'{spec}' is not 'module:factory'", "e.g. examples.lqr_controller:make_lqr")
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        module = importlib.import_module(module_name)
    except ImportError as error:
        raise ConfigError(field_name, f"cannot import '{module_name}' ({error})",
                          "run from the directory that holds it or install it") from None
    factory = getattr(module, attribute, None)
    if not callable(factory):
        raise ConfigError(field_name, f"'{module_name}' has no callable '{attribute}'",
                          "name a function returning a controller")
    return factory


def controller_source_digest(spec: str) -> str | None:
    """Content digest (16 hex) of the source file of a ``module:factory`` entry's module, so that a campaign's
    cached runs of a user controller are recomputed after its code is edited; None for a built-in name or a module
    that cannot be found (loading it then raises the ConfigError of :func:`load_factory`)."""
    if not is_user_controller(spec):
        return None
    if os.getcwd() not in sys.path:
        sys.path.append(os.getcwd())
    try:
        module_spec = importlib.util.find_spec(spec.partition(":")[0])
    except (ImportError, ValueError):
        return None
    origin = getattr(module_spec, "origin", None)
    if not origin or not os.path.isfile(origin):
        return None
    with open(origin, "rb") as handle:
        return hashlib.sha256(handle.read()).hexdigest()[:16]


def controller_sources(controllers: list[str] | tuple[str, ...]) -> dict[str, str]:
    """{entry: source digest} of the user controllers among ``controllers`` (:func:`controller_source_digest`)."""
    digests = {name: controller_source_digest(name) for name in controllers}
    return {name: digest for name, digest in digests.items() if digest is not None}


def make_user_controller(spec: str, field_name: str = "--controllers") -> Controller:
    """``factory()`` of a ``module:factory`` entry, checked to have ``reset`` and ``step``."""
    controller = load_factory(spec, field_name)()
    if not isinstance(controller, Controller):
        raise ConfigError(field_name, f"'{spec}' returned {type(controller).__name__}, without reset(context) and "
                          "step(x, t, reference)", "see docs/guides/controllers.md")
    return controller


def controller_name(controller: Any, default: str = "user") -> str:
    """The controller's ``name`` attribute, else ``default``."""
    return str(getattr(controller, "name", default))
