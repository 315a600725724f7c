"""cbopt: design and analysis of constant-bearing pursuit collectives.

The package follows one flow: a `PursuitGraph` plus alphas and gains form a
`CBSystem`; its symbolic CasADi models (`model_for`) feed simulation,
classification, equilibria, stability and station placement, each returning
frozen result objects.
"""

import importlib.metadata as _metadata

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

try:
    __version__ = _metadata.version("cbopt")
except _metadata.PackageNotFoundError:  # a source tree that was never installed
    __version__ = "0+unknown"
