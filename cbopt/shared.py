"""Shared memory blocks that a process pool's workers fill for their parent.

A block is a `multiprocessing.shared_memory.SharedMemory` named
``<prefix>-<pid>-<random>`` after the process that made it (so a test or a
user can tell its blocks from others'), with its pages reserved up front
where POSIX allows (a full ``/dev/shm`` then refuses the block at once rather
than killing a worker with SIGBUS mid-run). The maker unlinks it as soon as
the workers are done; the memory stays mapped by the arrays that view it
(`owned_view`) and goes with the last of them. Should the maker be killed,
`multiprocessing`'s resource tracker unlinks the block once the pool's
workers, which end with their parent (`cbopt.pools`), are gone.
"""

from __future__ import annotations

import contextlib
import os
import shutil
import uuid
from collections.abc import Iterator
from multiprocessing.shared_memory import SharedMemory

import numpy as np

__all__ = [
    "attached",
    "create_block",
    "owned_view",
]


def create_block(nbytes: int, prefix: str) -> SharedMemory | None:
    """A new block of `nbytes` bytes, space reserved; None if there is no room for it.

    Examples
    --------
    >>> block = create_block(80, "cbopt-doc")
    >>> block is None or block.name.startswith(f"cbopt-doc-{os.getpid()}-")
    True
    >>> if block is not None:
    ...     block.close()
    ...     block.unlink()
    """
    if os.path.isdir("/dev/shm") and shutil.disk_usage("/dev/shm").free < 2 * nbytes:
        return None
    name = f"{prefix}-{os.getpid()}-{uuid.uuid4().hex[:12]}"
    try:
        block = SharedMemory(name=name, create=True, size=max(1, nbytes))
    except OSError:
        return None
    fd = getattr(block, "_fd", -1)  # POSIX shm_open descriptor (CPython keeps it open)
    if fd >= 0 and hasattr(os, "posix_fallocate"):
        try:
            os.posix_fallocate(fd, 0, max(1, nbytes))
        except OSError:
            block.close()
            block.unlink()
            return None
    return block


class _Owner:
    """A read-only array interface onto a block, owning (and at last closing) the block."""

    def __init__(self, block: SharedMemory, shape: tuple[int, ...]) -> None:
        self._block = block
        view = np.ndarray(shape, dtype=float, buffer=block.buf)
        face = dict(view.__array_interface__)
        del view  # no export of the buffer may outlive this call: close() needs none
        face["data"] = (face["data"][0], True)
        self.__array_interface__ = face

    def __del__(self) -> None:
        with contextlib.suppress(BufferError, OSError):
            self._block.close()


def owned_view(block: SharedMemory, shape: tuple[int, ...]) -> np.ndarray:
    """A read-only float64 array of `shape` onto `block`, which it keeps mapped.

    The array (and every view of it) holds the block; the block is closed when
    the last of them is garbage. Unlinking the name first is fine.
    """
    return np.asarray(_Owner(block, shape))


@contextlib.contextmanager
def attached(name: str) -> Iterator[SharedMemory]:
    """The existing block `name` (in a worker), closed afterwards."""
    block = SharedMemory(name=name)
    try:
        yield block
    finally:
        try:
            block.close()
        except BufferError:  # a traceback still holds a view: the OS unmaps it at exit
            pass
