"""One BLAS thread for a block of small stacked matrix products (threadpoolctl).

Batched 6 x 6 (or 12 x 12) products and eigen-decompositions are far smaller than a BLAS
thread's start-up cost, so the hot paths (tuning's batched Riccati solves, the objective's
stacked products, the NMPC's condensing) run them on one thread; the process's pools are
inspected once (``threadpool_limits`` would inspect them on every call).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator

from threadpoolctl import ThreadpoolController


@functools.cache
def _controller() -> ThreadpoolController:
    return ThreadpoolController()


@contextlib.contextmanager
def one_blas_thread() -> Iterator[None]:
    """Limit every BLAS pool of the process to one thread inside the ``with`` block."""
    with _controller().limit(limits=1, user_api="blas"):
        yield
