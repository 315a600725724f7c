"""Exception types raised by cbopt for bad user input and failed solves.

Every error cbopt raises on purpose is a `CBoptError`; the command line turns
one into a short message on stderr and exit code 2. Anything else reaching the
command line is a bug in cbopt and is reported as an internal error (exit 1).
"""

__all__ = [
    "CBoptError",
    "GraphError",
    "OutputError",
    "ParameterError",
    "SimulationError",
    "TooLargeError",
]


class CBoptError(ValueError):
    """Base class for every error cbopt raises on bad input.

    It subclasses `ValueError`, so ``except ValueError`` catches it too. The
    message always says what is wrong and, where possible, what to change.
    """


class GraphError(CBoptError):
    """A pursuit graph is invalid (names the offending agent)."""


class ParameterError(CBoptError):
    """An angle, gain or other parameter is missing, malformed or not finite."""


class SimulationError(CBoptError):
    """A simulation request cannot be carried out as asked."""


class OutputError(CBoptError):
    """An output file or folder cannot be written as named (checked before any work)."""


class TooLargeError(CBoptError):
    """A request would need more memory or time than it can have (the message says how much)."""
