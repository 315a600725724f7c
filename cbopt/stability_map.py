"""Stability maps of the Prop 4.1 branch agent: a compiled, exact kernel.

The map is the plane of the paper's Prop 4.1 study (``studies/paper.toml``, the
``prop4.1`` boundary of `cbopt.study.boundaries`): graph ``1>2,2>1,3>1`` (agents
1 and 2 in mutual pursuit, agent 3 pursuing agent 1), with

- x: ``alpha_sum = alpha_1 + alpha_2`` (radians),
- y: ``alpha_branch = alpha_3`` (radians),
- fixed ``alpha_diff = alpha_1 - alpha_2`` (radians; the study uses pi/6),

so ``alpha_1 = (alpha_sum + alpha_diff)/2`` and ``alpha_2 = (alpha_sum -
alpha_diff)/2``. Angles may be any finite reals (only their sines and cosines
enter). At each point the equilibrium is the 2-cycle's pure-shape equilibrium
(Prop 3.2 with k = 1, the only admissible one: ``tau = (alpha_sum -
pi)/2``; ``alpha_sum = pi`` is circling), with agent 3 at ``theta_3 = pi -
alpha_3 + 2 tau``, ``rho_tilde_3 = sin(alpha_3 - tau)/sin(alpha_1 - tau)``. It
exists iff every ``sin(alpha_i - tau)`` is nonzero (beyond
`cbopt.equilibria.TOL`) with the reference agent's sign. tau, the stations and
the existence test are `cbopt.equilibria`'s own (`pure_shape_tau`,
`pure_shape_station`, `station_signs`, the definitions behind
`cbopt.equilibria.pure_shape`), evaluated symbolically.

The linearisation is agent 3's own 2x2 block in ``(theta_3, rho_tilde_3)`` of
the rescaled-time pure-shape Jacobian, exactly the block `cbopt.stability.stability`
reports: CasADi's algorithmic differentiation of the model's shape dynamics
(`cbopt.models.CBModel.pure_shape_jacobian`), evaluated symbolically at the
equilibrium, then the closed-form eigenvalues of a 2x2 matrix (trace,
determinant, discriminant). The general branch block's closed forms (det = 2 sin^2(alpha_1 - tau),
the trace formula) are what the tests compare against; they are not used here.

Speed: the scalar expression graph is replayed on MX vectors of `BLOCK` points
(one elementwise loop per operation, which gcc vectorises), compiled through
`cbopt.compiled.compiled`, and mapped over blocks (optionally on threads)
with zero-copy numpy buffers. Without a compiler (or with ``CBOPT_NO_COMPILE=1``) the same
Function runs in CasADi's virtual machine: identical results, slower.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Mapping
from dataclasses import dataclass
from types import MappingProxyType

import casadi as ca
import numpy as np

from ._law import CASADI
from .compiled import compiled
from .equilibria import TOL, pure_shape_station, pure_shape_tau, station_signs
from .errors import ParameterError
from .graph import PursuitGraph
from .models import model_for

__all__ = [
    "BLOCK",
    "GRAPH",
    "THREADS",
    "VERDICTS",
    "StabilityMap",
    "branch_kernel",
    "stability_map",
]

GRAPH = "1>2,2>1,3>1"
"""The Prop 4.1 graph: agents 1 <-> 2 in mutual pursuit, agent 3 pursues agent 1."""

VERDICTS = ("stable", "unstable", "marginal", "absent")
"""Verdict names by code: ``StabilityMap.verdict == k`` means ``VERDICTS[k]``."""

BLOCK = 512
"""Points per compiled kernel call (the vector length of the generated loops)."""

THREADS = 1
"""Default threads of the block map (CasADi ``thread`` map; the kernel is thread-safe).

One, because on the 2-vCPU machine this was tuned on a second thread never
helped: idle, 1e6 points took the same time on one or two threads, and with
another process busy two threads were 2.4x slower (32 ms against 78 ms). Try
``threads=2`` or more on machines with real idle cores.
"""

_MIN_THREAD_BLOCKS = 16  # below, starting threads costs more than it saves
_CHUNK = 64  # blocks per mapped call
_OUTPUTS = ("real_1", "real_2", "imag_1", "imag_2", "verdict")


@dataclass(frozen=True)
class StabilityMap:
    """Branch-agent eigenvalues and verdicts over the Prop 4.1 plane.

    All arrays are read-only; ``shape`` is the broadcast shape of the inputs.
    Eigenvalues are in rescaled time tau (divide by rho_12 for real time).
    Where the equilibrium does not exist (verdict ``absent``) every eigenvalue
    entry and `max_real` are NaN, so maps plot those cells blank.

    Attributes
    ----------
    alpha_sum : ndarray
        ``alpha_1 + alpha_2`` (radians), as given (broadcast, copied).
    alpha_branch : ndarray
        ``alpha_3`` (radians).
    alpha_diff : float
        ``alpha_1 - alpha_2`` (radians).
    real, imag : ndarray, shape ``(2, *shape)``
        Real and imaginary parts of agent 3's two eigenvalues: ``[0]`` has the
        larger real part (for a complex pair: the positive imaginary part), so
        ``imag[1] == -imag[0]``.
    verdict : ndarray of int8
        Codes into `VERDICTS`: ``stable`` if ``max_real < -tol``, ``unstable``
        if ``max_real > tol``, else ``marginal``; ``absent`` without equilibrium.
    counts : Mapping
        Verdict name -> number of points (every name of `VERDICTS` present;
        read-only).
    tol : float
        Verdict tolerance on the largest real part.
    compiled : bool
        Whether the compiled kernel ran (False: CasADi's virtual machine).
    threads : int
        Threads the kernel ran on.
    """

    alpha_sum: np.ndarray
    alpha_branch: np.ndarray
    alpha_diff: float
    real: np.ndarray
    imag: np.ndarray
    verdict: np.ndarray
    counts: Mapping[str, int]
    tol: float
    compiled: bool
    threads: int

    def __post_init__(self) -> None:
        for name in ("alpha_sum", "alpha_branch", "real", "imag", "verdict"):
            getattr(self, name).flags.writeable = False
        object.__setattr__(self, "counts", MappingProxyType(dict(self.counts)))

    @property
    def shape(self) -> tuple[int, ...]:
        """Shape of the map (the broadcast shape of the two axes)."""
        return self.verdict.shape

    @property
    def max_real(self) -> np.ndarray:
        """Largest real part of the two eigenvalues (NaN where absent)."""
        return self.real[0]

    @property
    def exists(self) -> np.ndarray:
        """Where the pure-shape equilibrium exists (boolean, shape `shape`)."""
        return self.verdict != VERDICTS.index("absent")

    @property
    def eigenvalues(self) -> np.ndarray:
        """The two eigenvalues as complex numbers, shape ``(2, *shape)``."""
        return self.real + 1j * self.imag

    def labels(self) -> np.ndarray:
        """Verdict names per point (a str array), as `cbopt.plotting` maps take them."""
        return np.asarray(VERDICTS)[self.verdict]


def stability_map(
    alpha_sum: np.ndarray | float,
    alpha_branch: np.ndarray | float,
    *,
    alpha_diff: float = math.pi / 6,
    tol: float = 1e-8,
    threads: int = THREADS,
) -> StabilityMap:
    """Agent 3's exact linear stability over the Prop 4.1 plane.

    Parameters
    ----------
    alpha_sum : array_like
        ``alpha_1 + alpha_2`` (radians): the map's x axis.
    alpha_branch : array_like
        ``alpha_3``, the branch agent's CB angle (radians): the map's y axis.
        Broadcast against `alpha_sum` (e.g. ``x[None, :]`` and ``y[:, None]``).
    alpha_diff : float
        ``alpha_1 - alpha_2`` (radians), fixed over the map; the default pi/6 is
        the paper study's. ``cos(alpha_diff / 2)`` must not vanish.
    tol : float
        Real parts within `tol` of zero give the verdict ``marginal`` (as in
        `cbopt.stability.stability`).
    threads : int
        Threads to spread the blocks over (used from 16 blocks of `BLOCK`
        points on). The results do not depend on it; see `THREADS`.

    Returns
    -------
    StabilityMap

    Raises
    ------
    ParameterError
        If an input is not real and finite, the axes do not broadcast, ``tol < 0``,
        or ``alpha_diff = pi`` (mod 2 pi: no pure-shape equilibrium anywhere).

    Notes
    -----
    Prop 4.1 (holds as printed; the general branch block): det = 2 cos^2(alpha_1 - beta) with
    beta = alpha_sum/2, and the equilibrium is stable iff
    ``2 cos(alpha_sum - alpha_3) + cos(alpha_3) < 0``; on the circling line
    (alpha_sum = pi) iff ``cos(alpha_3) > 0``.

    Examples
    --------
    >>> import numpy as np
    >>> s = np.linspace(0.0, 2 * np.pi, 5)
    >>> m = stability_map(s[None, :], np.array([[0.4], [2.0]]))
    >>> m.shape
    (2, 5)
    >>> [str(v) for v in m.labels()[:, 2]]  # alpha_sum = pi: circling
    ['stable', 'unstable']
    """
    d = _finite_scalar(alpha_diff, "alpha_diff")
    tol = _finite_scalar(tol, "tol")
    if abs(math.cos(0.5 * d)) <= TOL:
        raise ParameterError(
            f"alpha_diff = {d!r} makes alpha_1 - alpha_2 = pi: the 2-cycle has no pure-shape "
            "equilibrium; choose alpha_diff inside (-pi, pi)"
        )
    if tol < 0:
        raise ParameterError(f"tol must be >= 0, got {tol!r}")
    if not isinstance(threads, int) or threads < 1:
        raise ParameterError(f"threads must be a positive int, got {threads!r}")
    x, y = _real_array(alpha_sum, "alpha_sum"), _real_array(alpha_branch, "alpha_branch")
    try:
        x, y = np.broadcast_arrays(x, y)
    except ValueError as exc:
        raise ParameterError(
            f"alpha_sum {x.shape} and alpha_branch {y.shape} do not broadcast: give equal "
            "shapes or a row and a column (x[None, :], y[:, None])"
        ) from exc
    shape = x.shape
    x = np.array(x, dtype=float, order="C").reshape(-1)
    y = np.array(y, dtype=float, order="C").reshape(-1)
    _check_finite(x, "alpha_sum")
    _check_finite(y, "alpha_branch")
    kernel, is_compiled = _block_kernel(BLOCK)
    out = _evaluate(kernel, x, y, d, tol, threads)
    code = out[4].astype(np.int8)
    counts = [np.count_nonzero(code == k) for k in range(len(VERDICTS))]
    return StabilityMap(
        alpha_sum=x.reshape(shape),
        alpha_branch=y.reshape(shape),
        alpha_diff=d,
        real=out[0:2].reshape((2, *shape)),
        imag=out[2:4].reshape((2, *shape)),
        verdict=code.reshape(shape),
        counts={v: int(c) for v, c in zip(VERDICTS, counts, strict=True)},
        tol=tol,
        compiled=is_compiled,
        threads=threads if x.size // BLOCK >= _MIN_THREAD_BLOCKS else 1,
    )


# ------------------------------------------------------------------ input checks
def _finite_scalar(value: float, name: str) -> float:
    try:
        v = float(value)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be a real number, got {value!r}") from exc
    if not math.isfinite(v):
        raise ParameterError(f"{name} must be finite, got {v!r}")
    return v


def _real_array(value, name: str) -> np.ndarray:
    try:
        a = np.asarray(value)
        if np.iscomplexobj(a):
            raise TypeError("complex")
        return a.astype(float, copy=False)
    except (TypeError, ValueError) as exc:
        raise ParameterError(f"{name} must be real angles in radians ({exc})") from exc


def _check_finite(a: np.ndarray, name: str) -> None:
    """Raise unless every entry is finite (one cheap sum; the exact scan only if needed)."""
    with np.errstate(over="ignore", invalid="ignore"):
        if math.isfinite(float(np.sum(a))):
            return
    bad = np.flatnonzero(~np.isfinite(a))
    if bad.size:
        raise ParameterError(
            f"{name} must be finite: {bad.size} entr{'y is' if bad.size == 1 else 'ies are'} "
            f"not (first at flat index {bad[0]}: {a[bad[0]]!r}); remove NaN/inf angles"
        )


# ------------------------------------------------------------------ kernel
@functools.lru_cache(maxsize=1)
def branch_kernel() -> ca.Function:
    """The scalar kernel: one point of the map, from the model's exact Jacobian.

    ``(alpha_sum, alpha_branch, alpha_diff, tol) -> real_1, real_2, imag_1,
    imag_2, verdict`` (verdict as a float code into `VERDICTS`). An SX Function.

    Examples
    --------
    >>> out = branch_kernel()(math.pi, 0.4, math.pi / 6, 1e-8)
    >>> VERDICTS[int(out[4])]  # circling, cos(alpha_3) > 0
    'stable'
    """
    graph = PursuitGraph.from_string(GRAPH)
    jac = model_for(graph).pure_shape_jacobian
    if not jac.is_a("SXFunction"):
        jac = jac.expand()
    n, ref = graph.n, graph.components[0].reference
    one, two, b = graph.index(1), graph.index(2), graph.index(3)
    s, ab, d, tol = (ca.SX.sym(k) for k in ("alpha_sum", "alpha_branch", "alpha_diff", "tol"))
    alpha = [ca.SX(0.0)] * n
    alpha[one], alpha[two], alpha[b] = (s + d) / 2, (s - d) / 2, ab
    alpha = ca.vertcat(*alpha)
    tau = pure_shape_tau(s, 1, 2)  # Prop 3.2, k = 1 (the only admissible one)
    theta, sines, rho_tilde = pure_shape_station(alpha, tau, ref, CASADI)
    jac_state, _ = jac(theta, rho_tilde, alpha)
    block = jac_state[[b, n + b], [b, n + b]]
    signs = station_signs(sines, ref)
    exists = ca.SX(1.0)
    for i in range(n):
        exists = exists * signs[i]
    trace, det = block[0, 0] + block[1, 1], block[0, 0] * block[1, 1] - block[0, 1] * block[1, 0]
    half = trace / 2
    disc = half * half - det
    root = ca.sqrt(ca.fabs(disc))
    real = disc >= 0
    # real pair: the larger-magnitude root, then det / it (no cancellation)
    big = half + (2 * (half >= 0) - 1) * root
    small = det / (big + (big == 0))
    re1 = real * ca.fmax(big, small) + (1 - real) * half
    re2 = real * ca.fmin(big, small) + (1 - real) * half
    im1 = (1 - real) * root
    stable, unstable = re1 < -tol, re1 > tol
    code = unstable + 2 * (1 - stable - unstable)
    code = exists * code + 3 * (1 - exists)
    absent = ca.if_else(exists, 0.0, math.nan)  # NaN where there is no equilibrium
    outputs = ca.cse([re1 + absent, re2 + absent, im1 + absent, -im1 + absent, code])
    return ca.Function(
        "cb_branch_stability",
        [s, ab, d, tol],
        outputs,
        ["alpha_sum", "alpha_branch", "alpha_diff", "tol"],
        list(_OUTPUTS),
    )


def _elementwise(f: ca.Function, size: int, vector: tuple[bool, ...]) -> ca.Function:
    """Replay a scalar SX Function on MX vectors of `size` entries.

    Every SX instruction becomes one elementwise MX operation on whole vectors,
    so the generated C is one short loop per operation (which compilers
    vectorise) instead of `size` copies of the scalar code. Inputs flagged in
    `vector` have `size` entries, the others stay scalars (broadcast).

    Returns a Function with the same input and output names.
    """
    if not f.is_a("SXFunction"):
        raise TypeError(f"{f.name()} is not an SX Function")
    if not all(f.nnz_in(i) == 1 for i in range(f.n_in())) or not all(
        f.nnz_out(i) == 1 for i in range(f.n_out())
    ):
        raise ValueError(f"{f.name()} must have scalar inputs and outputs")
    args = [ca.MX.sym(f.name_in(i), size if vector[i] else 1) for i in range(f.n_in())]
    work: list = [None] * f.sz_w()
    outs: list = [None] * f.n_out()
    for k in range(f.n_instructions()):
        op, i, o = f.instruction_id(k), f.instruction_input(k), f.instruction_output(k)
        if op == ca.OP_INPUT:
            work[o[0]] = args[i[0]]
        elif op == ca.OP_OUTPUT:
            outs[o[0]] = work[i[0]]
        elif op == ca.OP_CONST:
            work[o[0]] = ca.MX(f.instruction_constant(k))
        elif len(i) == 1:
            work[o[0]] = ca.MX.unary(op, work[i[0]])
        elif len(i) == 2:
            work[o[0]] = ca.MX.binary(op, work[i[0]], work[i[1]])
        else:
            raise ValueError(f"{f.name()}: SX operation {op} cannot be replayed elementwise")
    outs = [ca.repmat(v, size, 1) if v.numel() == 1 else v for v in outs]
    return ca.Function(f"{f.name()}_{size}", args, outs, f.name_in(), f.name_out())


@functools.lru_cache(maxsize=4)
def _block_kernel(block: int) -> tuple[ca.Function, bool]:
    """The block kernel (compiled if possible) and whether it is compiled."""
    vec = _elementwise(branch_kernel(), block, (True, True, False, False))
    fast = compiled(vec, derivatives=False)
    return (vec, False) if fast is None else (fast, True)


@functools.lru_cache(maxsize=2 * _CHUNK)
def _mapped(blocks: int, threads: int) -> ca.Function:
    """The block kernel mapped over `blocks` blocks (threads when there are several)."""
    kernel = _block_kernel(BLOCK)[0]
    if blocks == 1:
        return kernel
    if threads == 1 or blocks < _MIN_THREAD_BLOCKS:
        return kernel.map(blocks, "serial")
    return kernel.map(blocks, "thread", threads)


def _call(f: ca.Function, args: list[np.ndarray], outs: list[np.ndarray]) -> None:
    """Evaluate `f` from and into contiguous float64 arrays (no copies)."""
    buf, trigger = f.buffer()
    for i, a in enumerate(args):
        buf.set_arg(i, memoryview(a))
    for j, r in enumerate(outs):
        buf.set_res(j, memoryview(r))
    trigger()


def _evaluate(
    kernel: ca.Function, x: np.ndarray, y: np.ndarray, d: float, tol: float, threads: int
) -> np.ndarray:
    """Kernel outputs for flat x, y as one ``(5, n)`` array (rows as `_OUTPUTS`).

    Full chunks of `_CHUNK` blocks go through one cached map (building a map of
    n blocks costs time linear in n, so maps are never built per size), the
    remaining full blocks through a map of their number, the last partial
    block padded.
    """
    n = x.size
    out = np.empty((len(_OUTPUTS), n))
    full, rest = divmod(n, BLOCK)
    lo = 0
    while full:
        blocks = min(full, _CHUNK)
        hi = lo + blocks * BLOCK
        scalars = [np.full(blocks, d), np.full(blocks, tol)]
        _call(_mapped(blocks, threads), [x[lo:hi], y[lo:hi], *scalars], list(out[:, lo:hi]))
        full -= blocks
        lo = hi
    if rest:
        px, py = np.zeros(BLOCK), np.zeros(BLOCK)  # padding: any finite point will do
        px[:rest], py[:rest] = x[lo:], y[lo:]
        tail = np.empty((len(_OUTPUTS), BLOCK))
        _call(kernel, [px, py, np.array([d]), np.array([tol])], list(tail))
        out[:, lo:] = tail[:, :rest]
    return out
