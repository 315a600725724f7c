"""Names of a package loaded on first use (PEP 562 module ``__getattr__``).

A package lists, per submodule, the names it re-exports; `lazy_names` gives it
the module-level ``__getattr__`` and ``__dir__`` that import a submodule only when
one of its names is first looked up, and the ``__all__`` of those names. The
package keeps ``if TYPE_CHECKING:`` imports of the same names for type checkers.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping

__all__ = ["lazy_names"]


def lazy_names(
    package: str, names: Mapping[str, tuple[str, ...]]
) -> tuple[Callable[[str], object], Callable[[], list[str]], list[str]]:
    """``(__getattr__, __dir__, __all__)`` of `package` re-exporting `names` lazily.

    Parameters
    ----------
    package : str
        The package's dotted name (its ``__name__``).
    names : mapping of str to tuple of str
        Submodule (relative to `package`) -> the names it provides.

    Examples
    --------
    >>> getattr_, dir_, all_ = lazy_names("cbopt", {"angles": ("wrap",)})
    >>> all_, getattr_("wrap").__name__
    (['wrap'], 'wrap')
    """
    module_of = {name: module for module, found in names.items() for name in found}
    public = sorted(module_of)

    def __getattr__(name: str) -> object:
        module = module_of.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f".{module}", package), name)
        vars(sys.modules[package])[name] = value  # later look-ups skip this function
        return value

    def __dir__() -> list[str]:
        return sorted({*vars(sys.modules[package]), *public})

    return __getattr__, __dir__, public
