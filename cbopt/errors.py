"""Exception types raised by cbopt for bad user input and failed solves."""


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
