"""Which library integrates a simulation: CVODES (CasADi) or heyoka.

`cbopt.simulate.simulate` and `cbopt.batch.simulate_batch` take
``engine="auto" | "cvodes" | "heyoka"``:

- ``"cvodes"``: CasADi's CVODES with the screening and collision refinement of
  `cbopt.simulate` (always available; the only engine for fixed-step RK4).
- ``"heyoka"``: heyoka's adaptive Taylor integrator, compiled by LLVM (the
  optional extra ``pip install "cbopt[heyoka]"``; `cbopt.engines.heyoka`).
  Collisions are exact terminal events ``rho_i^2 - d_c^2`` (direction:
  decreasing), so collision times come from event detection, not sampling.
- ``"auto"``: heyoka when it is installed, the method is CVODES and the
  system has at most `HEYOKA_MAX_AGENTS` agents; CVODES otherwise. heyoka's
  compile time and memory grow with the number of agents while its lead over
  CVODES shrinks (measured: 70-680x on colliding four-agent runs, even at
  1000 agents), so large formations stay on CVODES.

Importing heyoka costs about half a second, so this module only asks whether
it can be imported (`heyoka_available`) and leaves the import to the engine.
"""

from __future__ import annotations

import importlib
import importlib.util
import sys

from ..errors import SimulationError

__all__ = [
    "ENGINES",
    "HEYOKA_MAX_AGENTS",
    "INSTALL_HINT",
    "heyoka_available",
    "import_heyoka",
    "resolve",
]

ENGINES = ("auto", "cvodes", "heyoka")
HEYOKA_MAX_AGENTS = 500
"""``engine="auto"`` uses heyoka up to this many agents (per case)."""
INSTALL_HINT = 'pip install "cbopt[heyoka]"'


def heyoka_available() -> bool:
    """Whether heyoka can be imported (without importing it).

    Examples
    --------
    >>> isinstance(heyoka_available(), bool)
    True
    """
    if "heyoka" in sys.modules:
        return sys.modules["heyoka"] is not None
    return importlib.util.find_spec("heyoka") is not None


def import_heyoka():
    """The heyoka module, or a `SimulationError` saying how to install it.

    When neither heyoka nor sympy is imported yet, heyoka is imported without its
    optional sympy bridge (``heyoka.from_sympy`` / ``to_sympy``, which cbopt does not
    use), whose import costs about 0.5 s of every command that simulates. A program
    that wants the bridge too imports heyoka (or sympy) before cbopt uses it.
    """
    if sys.modules.get("heyoka") is not None:
        return sys.modules["heyoka"]
    blocked = "sympy" not in sys.modules
    if blocked:
        sys.modules["sympy"] = None  # makes heyoka's optional `import sympy` skip it
    try:
        return importlib.import_module("heyoka")
    except ImportError:
        raise SimulationError(
            f"engine 'heyoka' needs the heyoka package ({INSTALL_HINT}), or use engine='cvodes'"
        ) from None
    finally:
        if blocked and sys.modules.get("sympy", 0) is None:
            del sys.modules["sympy"]


def resolve(engine: str, n: int, method: str = "cvodes") -> str:
    """The engine that integrates a run: ``"cvodes"`` or ``"heyoka"``.

    Parameters
    ----------
    engine : {"auto", "cvodes", "heyoka"}
        What was asked for.
    n : int
        Agents per case.
    method : str
        The `cbopt.simulate.IntegratorMethod` name; heyoka replaces CVODES only
        (``"rk"`` always runs on CasADi).

    Raises
    ------
    SimulationError
        For an unknown engine, ``engine="heyoka"`` with another method than
        CVODES, or without heyoka installed.

    Examples
    --------
    >>> resolve("cvodes", 4)
    'cvodes'
    >>> resolve("auto", 4, "rk")
    'cvodes'
    """
    if engine not in ENGINES:
        raise SimulationError(f"unknown engine {engine!r}; choose one of {', '.join(ENGINES)}")
    if engine == "cvodes":
        return "cvodes"
    if engine == "heyoka":
        if method != "cvodes":
            raise SimulationError(
                f"engine 'heyoka' replaces CVODES and cannot run method {method!r}; "
                "use method 'cvodes' or engine 'cvodes'"
            )
        import_heyoka()
        return "heyoka"
    ok = method == "cvodes" and n <= HEYOKA_MAX_AGENTS and heyoka_available()
    return "heyoka" if ok else "cvodes"
