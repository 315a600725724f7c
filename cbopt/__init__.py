"""cbopt: design and analysis of constant-bearing pursuit collectives.

The package follows one flow: a `PursuitGraph` plus alphas and gains form a
`CBSystem`; its symbolic CasADi models (`model_for`) feed simulation,
classification, equilibria, stability and station placement, each returning
frozen result objects.

The names below are loaded on first use (PEP 562), so ``import cbopt.graph``,
``cbopt.angles`` or ``cbopt.study.spec`` does not import CasADi. ``cbopt.simulate``
and ``cbopt.classify`` are the functions (as ``from cbopt import simulate`` gives),
also after their modules of the same name have been imported.
"""

import importlib.metadata as _metadata
import sys as _sys
import types as _types
from typing import TYPE_CHECKING

from ._lazy import lazy_names as _lazy_names

_NAMES = {
    "classify": ("Outcome", "classify"),
    "errors": ("CBoptError", "GraphError", "ParameterError", "SimulationError"),
    "graph": ("PursuitGraph", "chain", "cycle", "cycle_with_branches", "random_graph"),
    "initial": ("manifold_state", "on_manifold", "random_state", "state_from_shape"),
    "models": ("CBModel", "model_for"),
    "simulate": ("Collision", "IntegratorMethod", "Trajectory", "simulate"),
    "system": ("CBSystem", "cb_system"),
}
__getattr__, __dir__, __all__ = _lazy_names(__name__, _NAMES)
_SHADOWED = frozenset(_NAMES) & frozenset(__all__)  # modules named like their function

try:
    __version__ = _metadata.version("cbopt")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"


class _Package(_types.ModuleType):
    """The package module: importing ``cbopt.simulate`` keeps ``cbopt.simulate`` the function.

    Python sets a package's attribute to a submodule once the submodule is loaded;
    for the submodules named like the function they define, the function is kept.
    """

    def __setattr__(self, name: str, value: object) -> None:
        if name in _SHADOWED and isinstance(value, _types.ModuleType):
            value = getattr(value, name)
        super().__setattr__(name, value)


_sys.modules[__name__].__class__ = _Package

if TYPE_CHECKING:
    from .classify import Outcome as Outcome
    from .classify import classify as classify
    from .errors import CBoptError as CBoptError
    from .errors import GraphError as GraphError
    from .errors import ParameterError as ParameterError
    from .errors import SimulationError as SimulationError
    from .graph import PursuitGraph as PursuitGraph
    from .graph import chain as chain
    from .graph import cycle as cycle
    from .graph import cycle_with_branches as cycle_with_branches
    from .graph import random_graph as random_graph
    from .initial import manifold_state as manifold_state
    from .initial import on_manifold as on_manifold
    from .initial import random_state as random_state
    from .initial import state_from_shape as state_from_shape
    from .models import CBModel as CBModel
    from .models import model_for as model_for
    from .simulate import Collision as Collision
    from .simulate import IntegratorMethod as IntegratorMethod
    from .simulate import Trajectory as Trajectory
    from .simulate import simulate as simulate
    from .system import CBSystem as CBSystem
    from .system import cb_system as cb_system
