"""Write the API reference pages of every public cbopt module (at ``builder-inited``).

A module is public when no part of its dotted name starts with an underscore. Each
gets ``api/generated/<module>.rst``: its docstring, an autosummary table, and the
functions and classes it defines, including those a package defines in private
submodules (``cbopt.periodic._orbits.Orbit`` is documented in `cbopt.periodic`) and
those a private top-level module defines for the module whose ``__all__`` lists them
(``cbopt._equilibrium_types.Equilibrium`` is documented in `cbopt.equilibria`).
Names a module re-exports from another public module are listed with a link to
their home. Files are rewritten only when their text changes, so incremental builds
stay incremental.
"""

from __future__ import annotations

import importlib
import inspect
import pkgutil
from pathlib import Path

import cbopt


def public_modules() -> list[str]:
    """Dotted names of cbopt's public modules, packages first within a package."""
    names = ["cbopt"]
    for info in pkgutil.walk_packages(cbopt.__path__, "cbopt."):
        parts = info.name.split(".")
        if not any(p.startswith("_") for p in parts[1:]):
            names.append(info.name)
    return sorted(names)


def _home(obj: object) -> str | None:
    module = getattr(obj, "__module__", None) or ""
    if not module.startswith("cbopt"):
        return None
    parts = module.split(".")
    while parts and any(p.startswith("_") for p in parts[1:]):
        parts.pop()
    return ".".join(parts)


def _published(module) -> tuple[str, ...]:
    return tuple(getattr(module, "__all__", ()))


def members(name: str) -> tuple[list[tuple[str, str]], list[str]]:
    """(kind, name) of the objects documented on `name`'s page; what a package re-exports.

    Re-exported paths are relative to `name` when they lie below it (autosummary's rule).
    """
    module = importlib.import_module(name)
    own, elsewhere = [], []
    for attr in dir(module):  # dir() and getattr() also see lazily loaded names (PEP 562)
        obj = getattr(module, attr)
        if attr.startswith("_") or not (inspect.isclass(obj) or inspect.isfunction(obj)):
            continue
        home = _home(obj)
        if home == "cbopt" != name and attr in _published(module) and attr not in cbopt.__all__:
            home = name  # defined in a private top-level module (cbopt._x), published here
        if home == name:
            if inspect.isclass(obj) and issubclass(obj, BaseException):
                own.append(("exception", attr))
            else:
                own.append(("class" if inspect.isclass(obj) else "function", attr))
        elif home and home != "cbopt" and hasattr(module, "__path__"):  # a package re-exports
            path = f"{home}.{getattr(obj, '__qualname__', attr)}"
            elsewhere.append(path.removeprefix(name + "."))
    return own, elsewhere


def module_page(name: str) -> str:
    """The reStructuredText of one module's page."""
    own, elsewhere = members(name)
    lines = [name, "=" * len(name), "", f".. automodule:: {name}", ""]
    if own:
        lines += [".. rubric:: Contents", "", ".. autosummary::", ""]
        lines += [f"   {attr}" for _, attr in own] + [""]
    if elsewhere:
        lines += [".. rubric:: Re-exported here", "", ".. autosummary::", ""]
        lines += [f"   ~{path}" for path in elsewhere] + [""]
    for kind, attr in own:
        lines += [f".. auto{kind}:: {attr}"]
        lines += {"class": ["   :members:"], "exception": ["   :show-inheritance:"]}.get(kind, [])
        lines += [""]
    return "\n".join(lines)


def summary_page(names: list[str]) -> str:
    """A table of every module (first docstring line) and the hidden toctree.

    Not autosummary: ``cbopt.simulate`` and ``cbopt.classify`` are also functions
    re-exported by `cbopt`, and autosummary would summarise those instead.
    """
    lines = [".. list-table::", "   :widths: 30 70", ""]
    for name in names:
        doc = (importlib.import_module(name).__doc__ or "").strip().split("\n")[0]
        lines += [f"   * - :mod:`{name}`", f"     - {doc}"]
    lines += ["", ".. toctree::", "   :hidden:", ""] + [f"   generated/{n}" for n in names]
    return "\n".join([*lines, ""])


def _write(path: Path, text: str) -> None:
    if not path.exists() or path.read_text() != text:
        path.write_text(text)


def generate(app) -> None:
    """Write ``api/generated/`` (the ``builder-inited`` hook)."""
    out = Path(app.srcdir) / "api" / "generated"
    out.mkdir(parents=True, exist_ok=True)
    names = public_modules()
    for name in names:
        _write(out / f"{name}.rst", module_page(name))
    _write(out / "summary.rst.inc", summary_page(names))
    for stale in out.glob("cbopt*.rst"):
        if stale.stem not in names:
            stale.unlink()


def setup(app):
    app.connect("builder-inited", generate)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
