"""Compiled CasADi Functions: generated C, the system compiler, an on-disk cache.

`compiled` turns a CasADi Function into an ``external`` one built from
CasADi-generated C (the Function plus its Jacobian and first forward
derivative, so solvers that differentiate it still work, exactly: the
derivative code is CasADi's AD, compiled). The shared library is cached on disk
under a SHA-256 of everything that determines it (the generated source, the
compiler's version, its flags, the CPU's instruction set and CasADi's version),
so each Function is compiled once per machine. Concurrent processes share
the result safely: one compiles while the others wait on a lock file, and the
library is written to a temporary name, then renamed.

A library is only loaded after it matched the SHA-256 stored beside it
(``<name>.so.sha256``, in ``sha256sum`` format); a truncated, corrupted or
foreign file is rebuilt, and if that fails too the caller gets None and uses
CasADi's virtual machine. The cache folder is created readable and writable
by its user only (mode 0700), and a folder that other users can write is not
used at all (loading a library runs its code).

Environment
-----------
``CBOPT_CACHE_DIR``
    Cache folder (default ``$XDG_CACHE_HOME/cbopt`` or ``~/.cache/cbopt``).
``CBOPT_CC``
    C compiler (default ``gcc``, else ``cc``).
``CBOPT_NO_COMPILE``
    Set to ``1`` to disable compilation: callers fall back to CasADi's
    interpreted virtual machine (the same results, slower).

Compilation failures never raise: `compiled` returns None (and warns once), and
callers use the interpreted Function instead.
"""

from __future__ import annotations

import contextlib
import functools
import hashlib
import hmac
import os
import platform
import shutil
import stat
import subprocess
import tempfile
import threading
import warnings
from collections.abc import Iterator
from pathlib import Path

import casadi as ca

__all__ = [
    "FLAGS",
    "cache_dir",
    "compiled",
    "compiler",
    "verified",
]

FLAGS = (
    "-O3",
    "-march=native",
    "-ffast-math",  # lets gcc call glibc's vectorised sin/cos (libmvec)
    "-fno-semantic-interposition",
    "-fPIC",
    "-shared",
)
"""Compiler flags (gcc): optimised for this CPU, vectorised libm."""

_LOCK = threading.Lock()


def cache_dir() -> Path:
    """Folder holding compiled libraries (created on demand, mode 0700)."""
    env = os.environ.get("CBOPT_CACHE_DIR")
    if env:
        return Path(env)
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "cbopt"


def compiler() -> str | None:
    """Path of the C compiler to use, or None when compiling is off or impossible."""
    if os.environ.get("CBOPT_NO_COMPILE", "").strip() not in ("", "0"):
        return None
    wanted = os.environ.get("CBOPT_CC")
    for name in (wanted,) if wanted else ("gcc", "cc"):
        path = shutil.which(name)
        if path:
            return path
    if wanted:
        _warn_once(
            f"CBOPT_CC={wanted!r} is not an executable compiler; using CasADi's "
            "interpreted virtual machine instead (same results, slower)",
        )
    return None


@functools.lru_cache(maxsize=8)
def _toolchain_id(cc: str) -> str:
    """Compiler version, flags, CPU features and CasADi version, as one string."""
    try:
        version = subprocess.run(
            [cc, "--version"], capture_output=True, text=True, timeout=30, check=False
        ).stdout.splitlines()[:1]
    except OSError:
        version = []
    cpu = platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith(("flags", "Features")):
                cpu += line
                break
    except OSError:
        pass
    return "|".join([*version, " ".join(FLAGS), cpu, ca.__version__])


def _sources(f: ca.Function, derivatives: bool) -> list[str]:
    """CasADi-generated C: `f`, and (in a second unit) its Jacobian and forward derivative."""
    units = [(f"{f.name()}_main", [f])]
    if derivatives:
        units.append((f"{f.name()}_der", [f.jacobian(), f.forward(1)]))
    out = []
    for prefix, functions in units:
        cg = ca.CodeGenerator(prefix, {"with_header": False})
        for g in functions:
            cg.add(g)
        out.append(cg.dump())
    return out


def _warn_once(text: str) -> None:
    """A RuntimeWarning; Python's default filter shows each text once per call site."""
    warnings.warn(text, RuntimeWarning, stacklevel=3)


def _private_folder(folder: Path) -> bool:
    """Create `folder` for this user only, or check an existing one; False if unsafe."""
    try:
        if not folder.exists():
            folder.mkdir(mode=0o700, parents=True, exist_ok=True)
            folder.chmod(0o700)
        st = folder.stat()
    except OSError as exc:
        problem = f"cannot be created: {exc.strerror or exc}"
    else:
        problem = ""
        if not stat.S_ISDIR(st.st_mode):
            problem = "is not a folder"
        elif hasattr(os, "getuid") and st.st_uid != os.getuid():
            problem = "belongs to another user"
        elif st.st_mode & 0o022:
            problem = "is writable by other users (chmod 700 it)"
    if problem:
        _warn_once(
            f"the compile cache {folder} {problem}; using CasADi's interpreted virtual "
            "machine instead (same results, slower)",
        )
    return not problem


def _digest(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


def _sidecar(target: Path) -> Path:
    return target.with_name(target.name + ".sha256")


def verified(target: Path) -> bool:
    """Whether the library `target` exists and matches the SHA-256 stored beside it."""
    try:
        expected = _sidecar(target).read_text().split()[0]
        return hmac.compare_digest(expected, _digest(target))
    except (OSError, IndexError, ValueError):
        return False


@contextlib.contextmanager
def _exclusive(target: Path) -> Iterator[None]:
    """Hold a lock file beside `target` (other processes building it wait)."""
    try:
        import fcntl
    except ImportError:  # no POSIX locks: the atomic renames alone keep the cache sound
        yield
        return
    fd = os.open(target.with_name(target.name + ".lock"), os.O_RDWR | os.O_CREAT, 0o600)
    try:
        fcntl.flock(fd, fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)


def _build(sources: list[str], target: Path, cc: str) -> None:
    """Compile `sources` into the shared library `target` and its checksum (atomically).

    The first unit (the Function itself) is optimised fully; derivative units,
    which simulation only needs to exist (functional iteration never evaluates
    them), at ``-O1``, which halves their compile time. Units compile in parallel.
    """
    with tempfile.TemporaryDirectory(dir=target.parent) as tmp:
        objects, procs = [], []
        for k, source in enumerate(sources):
            c_file, o_file = Path(tmp) / f"u{k}.c", Path(tmp) / f"u{k}.o"
            c_file.write_text(source)
            flags = [f for f in FLAGS if f != "-shared"]
            if k:
                flags = ["-O1" if f == "-O3" else f for f in flags]
            cmd = [cc, *flags, "-c", str(c_file), "-o", str(o_file)]
            procs.append(subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True))
            objects.append(str(o_file))
        errors = [p.communicate(timeout=600)[1] for p in procs]
        so_file = Path(tmp) / "f.so"
        if all(p.returncode == 0 for p in procs):
            link = subprocess.run(
                [cc, "-shared", *objects, "-o", str(so_file), "-lm"],
                capture_output=True,
                text=True,
                timeout=600,
                check=False,
            )
            errors.append(link.stderr)
        if not so_file.exists():
            text = " ".join(e.strip() for e in errors if e and e.strip())
            raise OSError(text[-2000:] or f"{cc} failed")
        sum_file = Path(tmp) / "f.sha256"
        sum_file.write_text(f"{_digest(so_file)}  {target.name}\n")
        os.replace(so_file, target)
        os.replace(sum_file, _sidecar(target))


def _load(name: str, target: Path) -> ca.Function | None:
    """The external Function `name` from `target`, or None if it does not load."""
    try:
        return ca.external(name, str(target))
    except RuntimeError:
        return None


def compiled(f: ca.Function, *, derivatives: bool = True) -> ca.Function | None:
    """An ``external`` Function computing the same as `f` from compiled C.

    Parameters
    ----------
    f : casadi.Function
        Any code-generatable CasADi Function (SX or MX).
    derivatives : bool
        Also compile its Jacobian and first forward derivative, so that
        integrators can differentiate the result (CVODES needs the Jacobian's
        sparsity even when it never evaluates it).

    Returns
    -------
    casadi.Function or None
        The compiled Function (same name, inputs and outputs), or None when no
        compiler is available, compiling is disabled (``CBOPT_NO_COMPILE=1``),
        the cache folder is not private, or compilation or loading failed (a
        RuntimeWarning says why, once).

    Examples
    --------
    >>> import math
    >>> x = ca.SX.sym("x", 3)
    >>> g = compiled(ca.Function("g", [x], [ca.sin(x) * x]))
    >>> g is None or abs(float(g([1, 2, 3])[2]) - 3 * math.sin(3)) < 1e-12
    True
    """
    cc = compiler()
    if cc is None or not _private_folder(cache_dir()):
        return None
    sources = _sources(f, derivatives)
    key = hashlib.sha256(("".join(sources) + _toolchain_id(cc)).encode()).hexdigest()[:24]
    target = cache_dir() / f"{f.name()}_{key}.so"
    with _LOCK:
        unloadable = False
        if verified(target):
            fast = _load(f.name(), target)
            if fast is not None:
                return fast
            unloadable = True  # it matches its checksum, yet does not load: rebuild it
        try:
            with _exclusive(target):
                if unloadable or not verified(target):  # else another process just built it
                    _build(sources, target, cc)
        except (OSError, subprocess.SubprocessError) as exc:
            _warn_once(
                f"cbopt could not compile {f.name()!r} ({exc}); using CasADi's "
                "interpreted virtual machine instead (same results, slower)",
            )
            return None
        fast = _load(f.name(), target) if verified(target) else None
    if fast is None:
        _warn_once(
            f"cbopt could not load the compiled {f.name()!r} from {target}; using CasADi's "
            "interpreted virtual machine instead (same results, slower)",
        )
    return fast
