"""Worker threads that step a batch of observers in column blocks.

A batch of ``N`` observers on the compiled kernel (:mod:`observers.implicit_kernel`) can
be split into ``k`` column blocks ``[lo, hi)``, each in its own buffer, and the blocks
stepped at once by worker threads (the kernel releases the GIL). Each observer's
arithmetic is independent of the others', so the estimates are bit-identical to one
block. An update is two-phase, so that a failure changes no block: every block advances
(kernel phase 1), and only when none became non-finite do all store (phase 2).

The pool is shared by all threaded observers and created on first use; a forked child
process, which inherits no threads, creates its own.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["MIN_BLOCK", "block_bounds", "check_threads", "cpus", "pool", "step_blocks"]

#: Fewest observers per column block of a threaded batch (``threads=None``). Handing a
#: block to a worker thread and back costs about 0.1 ms here (2 shared cores), the
#: kernel about 0.15-0.2 us per observer: two threads pay off from about 2048 observers
#: on (measured: 1.2-1.5x at 4096 and 8192, 0.75x at 1024).
MIN_BLOCK = 2048

_POOL: tuple[int, ThreadPoolExecutor] | None = None


def cpus() -> int:
    """CPUs this process may run on (its affinity mask where the OS has one)."""
    if hasattr(os, "sched_getaffinity"):
        return max(1, len(os.sched_getaffinity(0)))
    return os.cpu_count() or 1


def pool() -> ThreadPoolExecutor:
    """The worker threads shared by all threaded observers (created on first use, and
    again in a forked child process, which inherits no threads)."""
    global _POOL
    pid = os.getpid()
    if _POOL is None or _POOL[0] != pid:
        _POOL = (pid, ThreadPoolExecutor(max_workers=cpus(), thread_name_prefix="spr"))
    return _POOL[1]


def check_threads(threads: Any) -> int | None:
    """``threads`` as an ``int >= 1``, or ``None`` (``ValueError`` otherwise)."""
    if threads is not None and (
        isinstance(threads, bool) or not isinstance(threads, (int, np.integer)) or threads < 1
    ):
        raise ValueError(f"threads must be an int >= 1 or None, got {threads!r}")
    return None if threads is None else int(threads)


def block_bounds(threads: int | None, N: int) -> list[int]:
    """Bounds ``[b_0 = 0, ..., b_k = N]`` of the column blocks ``[b_j, b_{j+1})`` of ``N``
    observers, about ``N/k`` each: ``k = threads`` (at most ``N``), or with
    ``threads=None`` one block per :data:`MIN_BLOCK` observers, at most one per CPU."""
    if threads is None:
        k = max(1, min(cpus(), N // MIN_BLOCK))
    else:
        k = max(1, min(threads, N))
    return [N * j // k for j in range(k + 1)]


def step_blocks(
    kernel: Callable[..., int],
    coef: NDArray[np.float64],
    bufs: Sequence[NDArray[np.float64]],
    bounds: Sequence[int],
) -> int:
    """One update of every block: ``kernel(coef, buf, phase)`` on each buffer.

    One block is updated in one call (phase 0). Several advance in parallel (phase 1, the
    first on the calling thread, the others on :func:`pool`), then all store (phase 2)
    unless one failed.

    Returns
    -------
    int
        ``-1``, or the batch index of the first observer whose estimate became non-finite
        (then no block changed).
    """
    if len(bufs) == 1:
        return kernel(coef, bufs[0], 0)
    jobs = [pool().submit(kernel, coef, b, 1) for b in bufs[1:]]
    bads = [kernel(coef, bufs[0], 1), *(job.result() for job in jobs)]
    bad = next((lo + b for lo, b in zip(bounds, bads, strict=False) if b >= 0), -1)
    if bad < 0:
        for b in bufs:
            kernel(coef, b, 2)
    return bad
