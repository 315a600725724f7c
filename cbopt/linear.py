"""Linear models of CB collectives at an equilibrium, as python-control systems.

This is the only cbopt module that imports python-control, and only when a
function needs it (the import costs about a second; poles and damping tables
come from the eigenvalues of ``A`` directly, as python-control computes them).

Coordinates (rescaled time tau)
-------------------------------
The reduced dynamics are the pure-shape dynamics on the CB manifold (paper eqs.
12-16) with the bearing angles ``alpha`` as inputs. They are first linearised in
similarity coordinates ``w`` (`cbopt.models`; closure holds by construction, see
the theory chapter, 'The unconstrained-closure pitfall'), exactly, by CasADi AD:
``A_w = d w'/d w`` and ``B_w = d w'/d alpha`` at
``w* = similarity_from_full(eq.full_state())``. The state is then changed to

    z = Phi(w) = (w of the cycle's free agents, in agent order;
                  then (theta_b, rho_tilde_b) of each branch agent b in tier order),

with ``T = d Phi/d w`` the exact Jacobian of `CBModel.similarity_shape`, so
``A = T A_w T^-1`` and ``B = T B_w``. In these coordinates ``A`` is block
lower-triangular and each branch agent's 2x2 diagonal block is the paper's
generalJacobian (Prop 4.1; docs: theory, 'The general branch block'). The outputs are the
station errors ``(theta_b - theta_b*, rho_tilde_b - rho_tilde_b*)`` of every branch
agent (rows of the identity); ``D = 0``.

Units: ``theta`` and ``alpha`` in radians, ``w`` and ``rho_tilde`` scale-free
(reference arc = 1), derivatives with respect to tau (``d tau = dt / rho_ref``).
Real time divides ``A`` and ``B`` by ``rho_ref`` (instantaneous for spirals, whose
scale changes).

Input convention: positions are continuous when an ``alpha`` steps (the heading
snaps to the new CB manifold; the fast heading transient of gain ``mu`` is not
modelled). For the rows of ``alpha_b``'s own agent this equals the derivative of
the pure-shape dynamics at fixed ``(theta, rho_tilde)``; an agent ``c`` pursuing
``b`` (chains) additionally sees ``theta_c`` move with ``b``'s heading.

Names: states ``"w_x[3]"``, ``"w_y[3]"``, ``"theta[4]"``, ``"rho_tilde[4]"``;
inputs ``"alpha[4]"``; outputs ``"theta_err[4]"``, ``"rho_tilde_err[4]"`` (the
user's labels inside the brackets).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, NamedTuple

import casadi as ca
import numpy as np

from ._linear_results import AgentControllability as AgentControllability
from ._linear_results import Controllability as Controllability
from ._linear_results import DampingTable as DampingTable
from ._structure import maybe_expand
from .equilibria import Equilibrium
from .graph import Label
from .models import GraphStructure, model_for, model_for_structure

__all__ = [
    "TIMES",
    "AgentControllability",
    "Controllability",
    "DampingTable",
    "LinearResponses",
    "Linearization",
    "controllability",
    "damping_table",
    "linearize",
    "lqr_gain",
    "poles",
    "responses",
]

if TYPE_CHECKING:
    import control as ct

TIMES = ("tau", "t")


@dataclass(frozen=True)
class Linearization:
    """Linear model ``z' = A z + B u``, ``y = C z + D u`` at an equilibrium (tau).

    Attributes
    ----------
    equilibrium : Equilibrium
        Where the model is taken (must exist).
    a, b, c, d : ndarray
        State-space matrices in rescaled time tau (read-only), in the state,
        input and output orders below. ``u`` is the perturbation of the input
        agents' ``alpha`` (radians).
    states, inputs, outputs : tuple of str
        Signal names (see the module docstring).
    transform : ndarray
        ``T = d z / d w`` at the equilibrium: a perturbation ``dw`` of the
        similarity coordinates (column-major ``vec``) is ``dz = T dw``.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
    >>> lin = linearize(circling(s))
    >>> lin.states, lin.inputs
    (('theta[3]', 'rho_tilde[3]'), ('alpha[3]',))
    """

    equilibrium: Equilibrium
    a: np.ndarray
    b: np.ndarray
    c: np.ndarray
    d: np.ndarray
    states: tuple[str, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    transform: np.ndarray

    def to_statespace(self, time: str = "tau", rho_ref: float = 1.0) -> ct.StateSpace:
        """The model as a named `control.StateSpace` (continuous time).

        Parameters
        ----------
        time : {"tau", "t"}
            ``"tau"``: rescaled time (the stored matrices). ``"t"``: real time,
            ``A / rho_ref`` and ``B / rho_ref``.
        rho_ref : float
            Reference arc length (> 0) for real time; ignored for ``"tau"``.

        Examples
        --------
        >>> import math
        >>> from cbopt import cb_system
        >>> from cbopt.equilibria import circling
        >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
        >>> sys = linearize(circling(s)).to_statespace("t", rho_ref=2.0)
        >>> sys.nstates, sys.ninputs, sys.noutputs
        (2, 1, 2)
        """
        scale = 1.0 / _rho_ref(time, rho_ref)
        eq = self.equilibrium
        return _control().ss(
            self.a * scale,
            self.b * scale,
            self.c,
            self.d,
            states=list(self.states),
            inputs=list(self.inputs),
            outputs=list(self.outputs),
            name=f"cb_{eq.kind}{'' if eq.k is None else eq.k}_{time}",
        )


def _control():
    """The python-control module, imported on first use."""
    import control

    return control


def _rho_ref(time: str, rho_ref: float) -> float:
    if time not in TIMES:
        raise ValueError(f"time must be 'tau' (rescaled) or 't' (real), got {time!r}")
    if time == "tau":
        return 1.0
    rho = float(rho_ref)
    if not (math.isfinite(rho) and rho > 0):
        raise ValueError(f"rho_ref must be finite and > 0, got {rho_ref!r}")
    return rho


@functools.lru_cache(maxsize=64)
def _shape_map_jacobian(structure: GraphStructure) -> ca.Function:
    """Exact ``d theta / d vec(w)`` and ``d rho_tilde / d vec(w)``, built once per structure."""
    model = model_for_structure(structure)
    w = ca.MX.sym("w", 2, structure.free.size)
    alpha = ca.MX.sym("alpha", structure.n)
    theta, rho_tilde, _ = model.similarity_shape(w, alpha)
    f = ca.Function(
        "cb_shape_map_jac",
        [w, alpha],
        [ca.jacobian(theta, ca.vec(w)), ca.jacobian(rho_tilde, ca.vec(w))],
        ["w", "alpha"],
        ["jac_theta_w", "jac_rho_tilde_w"],
    )
    return maybe_expand(f, structure.n)


def _frozen(x: np.ndarray) -> np.ndarray:
    out = np.array(x, dtype=float)
    out.setflags(write=False)
    return out


def linearize(eq: Equilibrium, inputs: Sequence[Label] | None = None) -> Linearization:
    """Linearise the pure-shape dynamics at an equilibrium, alphas as inputs.

    Parameters
    ----------
    eq : Equilibrium
        An existing equilibrium (`cbopt.equilibria`).
    inputs : sequence of Label, optional
        Agents whose bearing angle perturbation is an input, in this order.
        Default: every branch agent in tier order. Cycle agents are allowed (their
        alpha moves the whole formation's equilibrium).

    Returns
    -------
    Linearization
        Exact (AD) matrices in rescaled time, coordinates as in the module
        docstring.

    Raises
    ------
    ValueError
        If the equilibrium does not exist, it has no shape state (a lone
        2-cycle), or an input label is unknown or repeated.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> lin = linearize(circling(s))
    >>> lin.states
    ('w_x[3]', 'w_y[3]', 'theta[4]', 'rho_tilde[4]')
    >>> lin.outputs
    ('theta_err[4]', 'rho_tilde_err[4]')
    """
    if not eq.exists:
        raise ValueError(f"the {eq.kind} equilibrium does not exist: {eq.reason}")
    graph = eq.system.graph
    comp = graph.components[0]
    model = model_for(graph)
    structure = model.structure
    free = [int(i) for i in structure.free]
    if not free:
        raise ValueError(
            "this component is a lone 2-cycle: its pure shape has no state to linearise "
            "(add a branch agent or use a longer cycle)"
        )
    if isinstance(inputs, str | int):
        raise ValueError(f"inputs must be a sequence of agent labels, e.g. [{inputs!r}]")
    input_idx = list(comp.branch_order) if inputs is None else [graph.index(x) for x in inputs]
    if len(set(input_idx)) != len(input_idx):
        raise ValueError(f"input agents repeat: {list(inputs or [])}; give each agent once")
    alpha = np.asarray(eq.system.alpha, dtype=float)
    w = model.similarity_from_full(eq.full_state()).full()
    jac_w, jac_alpha = (np.asarray(m.full()) for m in model.similarity_jacobian(w, alpha))
    jt, jr = (np.asarray(m.full()) for m in _shape_map_jacobian(structure)(w, alpha))
    slot = {agent: k for k, agent in enumerate(free)}
    nw = 2 * len(free)
    cycle_free = [i for i in free if graph.tier[i] == 0]
    rows, states = [], []
    for i in cycle_free:
        lab = graph.label(i)
        for d, name in ((0, "w_x"), (1, "w_y")):
            e = np.zeros(nw)
            e[2 * slot[i] + d] = 1.0
            rows.append(e)
            states.append(f"{name}[{lab}]")
    for b in comp.branch_order:
        lab = graph.label(b)
        rows.extend([jt[b], jr[b]])
        states.extend([f"theta[{lab}]", f"rho_tilde[{lab}]"])
    t_mat = np.vstack(rows)
    a_z = np.linalg.solve(t_mat.T, (t_mat @ jac_w).T).T  # T A_w T^-1
    b_z = t_mat @ jac_alpha[:, input_idx]
    nb = len(comp.branch_order)
    c_mat = np.zeros((2 * nb, t_mat.shape[0]))
    c_mat[:, 2 * len(cycle_free) :] = np.eye(2 * nb)
    outputs = tuple(
        f"{name}[{graph.label(b)}]"
        for b in comp.branch_order
        for name in ("theta_err", "rho_tilde_err")
    )
    return Linearization(
        eq,
        _frozen(a_z),
        _frozen(b_z),
        _frozen(c_mat),
        _frozen(np.zeros((2 * nb, len(input_idx)))),
        tuple(states),
        tuple(f"alpha[{graph.label(i)}]" for i in input_idx),
        outputs,
        _frozen(t_mat),
    )


def poles(lin: Linearization, time: str = "tau", rho_ref: float = 1.0) -> np.ndarray:
    """Poles of the linear model, in tau or real time.

    The eigenvalues of ``A`` (divided by ``rho_ref`` in real time), as
    `control.poles` computes them for `Linearization.to_statespace`.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
    >>> bool(poles(linearize(circling(s))).real.max() < 0)
    True
    """
    scale = 1.0 / _rho_ref(time, rho_ref)
    return np.asarray(np.linalg.eigvals(lin.a * scale), dtype=complex).reshape(-1)


def damping_table(lin: Linearization, time: str = "tau", rho_ref: float = 1.0) -> DampingTable:
    """Natural frequency, damping ratio and time constant of every pole (of `poles`).

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
    >>> table = damping_table(linearize(circling(s)))
    >>> len(table), sorted(table.rows()[0])
    (2, ['pole', 'time_constant', 'wn', 'zeta'])
    """
    pls = poles(lin, time, rho_ref)
    re, wn = pls.real, np.abs(pls)
    with np.errstate(invalid="ignore", divide="ignore"):
        zeta = -re / wn
    with np.errstate(divide="ignore"):
        tc = np.where(re != 0.0, -1.0 / np.where(re != 0.0, re, 1.0), math.inf)
    return DampingTable(pls, np.asarray(wn, float), np.asarray(zeta, float), tc, time)


class LinearResponses(NamedTuple):
    """Responses of a linear model, each a `control.TimeResponseData`.

    Attributes
    ----------
    time_unit : {"tau", "t"}
    step : control.TimeResponseData or None
        Unit (1 rad) step of each input alpha (`control.step_response`, not
        squeezed): ``outputs[i, j, k]`` is output i's response to a step of
        input j at ``time[k]``, named by ``output_labels`` and ``input_labels``.
        None without inputs.
    initial : control.TimeResponseData or None
        Free response from the initial state (`control.initial_response`, with
        the states): ``states[i, k]``, ``outputs[i, k]``. None without one.
    """

    time_unit: str
    step: ct.TimeResponseData | None
    initial: ct.TimeResponseData | None


def responses(
    lin: Linearization,
    timepts: Sequence[float] | float | None = None,
    initial_state: Mapping[str, float] | Sequence[float] | None = None,
    time: str = "tau",
    rho_ref: float = 1.0,
) -> LinearResponses:
    """Step responses to every input and the free response from a state.

    Uses `control.step_response` and `control.initial_response`; the signals
    carry the model's names (module docstring).

    Parameters
    ----------
    timepts : array_like or float, optional
        Time points, or the final time, in the chosen unit; default chosen by
        python-control from the poles.
    initial_state : mapping or sequence, optional
        Initial deviation ``z(0)``: a full vector in state order, or
        ``{state name: value}`` (others 0). If omitted, no free response.
    time : {"tau", "t"}
    rho_ref : float
        Reference arc length for real time.

    Returns
    -------
    LinearResponses

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>1,3>1", [math.pi / 3, 2 * math.pi / 3, 0.4])
    >>> r = responses(linearize(circling(s)), 40.0, {"theta[3]": 0.1})
    >>> r.step.input_labels, r.step.output_labels
    (['alpha[3]'], ['theta_err[3]', 'rho_tilde_err[3]'])
    >>> bool(abs(r.initial.states[r.initial.state_labels.index("theta[3]"), -1]) < 1e-3)
    True
    """
    sys = lin.to_statespace(time, rho_ref)
    step = _control().step_response(sys, timepts, squeeze=False) if lin.inputs else None
    free = None
    if initial_state is not None:
        x0 = _initial_vector(lin, initial_state)
        free = _control().initial_response(sys, timepts, x0, return_states=True, squeeze=False)
    return LinearResponses(time, step, free)


def _initial_vector(lin: Linearization, initial_state) -> np.ndarray:
    n = len(lin.states)
    if isinstance(initial_state, Mapping):
        x0 = np.zeros(n)
        for name, value in initial_state.items():
            if name not in lin.states:
                raise ValueError(f"unknown state {name!r}: states are {list(lin.states)}")
            x0[lin.states.index(name)] = float(value)
        return x0
    x0 = np.asarray(initial_state, dtype=float).reshape(-1)
    if x0.size != n:
        raise ValueError(f"initial_state needs {n} values ({list(lin.states)}), got {x0.size}")
    return x0


def controllability(lin: Linearization) -> Controllability:
    """Controllability of the whole model and of each branch agent's own block.

    The whole model uses `control.ctrb` of ``(A, B)``. For each branch agent b
    among the inputs, its own pair (the 2x2 diagonal block of ``A`` in
    ``(theta_b, rho_tilde_b)`` and ``B``'s rows there in the column of
    ``alpha_b``) is tested: can ``alpha_b`` alone steer b's station when the agents
    ahead of it hold theirs? Time scaling does not change ranks.

    Examples
    --------
    >>> import math
    >>> from cbopt import cb_system
    >>> from cbopt.equilibria import circling
    >>> s = cb_system("1>2,2>3,3>1,4>1", [math.pi/3, math.pi/4, 5*math.pi/12, math.pi/6])
    >>> rep = controllability(linearize(circling(s)))
    >>> rep.rank, rep.agents[4].controllable
    (2, True)
    """
    n = lin.a.shape[0]
    rank = int(np.linalg.matrix_rank(_control().ctrb(lin.a, lin.b))) if lin.inputs else 0
    agents = {}
    graph = lin.equilibrium.system.graph
    for b in graph.components[0].branch_order:
        lab = graph.label(b)
        name = f"alpha[{lab}]"
        if name not in lin.inputs:
            continue
        i = lin.states.index(f"theta[{lab}]")
        j = lin.inputs.index(name)
        block = lin.a[i : i + 2, i : i + 2]
        col = lin.b[i : i + 2, j : j + 1]
        wc = np.asarray(_control().ctrb(block, col))
        r = int(np.linalg.matrix_rank(wc))
        agents[lab] = AgentControllability(lab, r, r == 2, float(np.linalg.det(wc)))
    return Controllability(rank, n, rank == n, n - rank, agents)


def lqr_gain(a, b, q, r) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Continuous-time LQR gain by `control.lqr` (python-control's convention).

    Minimises ``integral (z' Q z + v' R v)`` for ``z' = A z + B v`` with the
    feedback ``v = -K z``. The same ``K`` serves rescaled and real time (scaling
    time scales the cost by a constant and the poles by ``1/rho_ref``).

    Returns
    -------
    gain : ndarray (m, n)
        ``K`` (apply ``v = -K z``).
    riccati : ndarray (n, n)
        The stabilising solution ``S`` of the algebraic Riccati equation.
    poles : ndarray of complex (n,)
        Closed-loop poles, the eigenvalues of ``A - B K``.

    Examples
    --------
    >>> k, s, e = lqr_gain([[0.0, 1.0], [0.0, 0.0]], [[0.0], [1.0]], [[1.0, 0.0], [0.0, 1.0]], 1.0)
    >>> bool(np.all(e.real < 0))
    True
    """
    k, s, e = _control().lqr(np.atleast_2d(a), np.atleast_2d(b), np.atleast_2d(q), np.atleast_2d(r))
    return np.asarray(k, dtype=float), np.asarray(s, dtype=float), np.asarray(e, dtype=complex)
