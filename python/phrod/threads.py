"""How many threads the linear-algebra library under NumPy and SciPy may use.

phrod's dense linear algebra works on matrices of a few hundred rows (a loop's linearisation at
n = 10 is 124 x 124): OpenBLAS's threads cost more in start-up and contention than they buy
there, and on a machine whose cores are busy they cost several times the work (measured, issue
22: the 81-point gain map took 30-33 s wall with OpenBLAS's default threads and 4.4 s with one,
on this 2-core machine while other processes ran). Work made of many such small problems runs
inside ``single_threaded_blas()``; the sweep engine's worker processes get the same limit
through their environment (phrod.sweep.engine).
"""

from __future__ import annotations

import contextlib
import functools

__all__ = ["single_threaded_blas", "with_single_threaded_blas"]


@contextlib.contextmanager
def single_threaded_blas():
    """One BLAS thread in this process for the block (threadpoolctl: restored after it)."""
    from threadpoolctl import threadpool_limits

    with threadpool_limits(limits=1, user_api="blas"):
        yield


def with_single_threaded_blas(function):
    """The decorator form of ``single_threaded_blas``."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        with single_threaded_blas():
            return function(*args, **kwargs)

    return wrapper
