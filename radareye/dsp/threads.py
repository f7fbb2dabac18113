"""BLAS thread control for the real-time path.

The fast beamformer's matrix product (16 x 256 x 64 complex at the default grid) is small: on a loaded
machine OpenBLAS's thread pool makes it several times *slower* than one thread (``benchmarks/latency_dsp.py``
prints ``beamform_pool_ms`` beside the one-thread ``beamform_ms``). A process that runs the pipeline in
real time should therefore use one BLAS thread: set ``OPENBLAS_NUM_THREADS=1`` before numpy is imported, or
call :func:`set_blas_threads` (it uses ``threadpoolctl`` when installed, otherwise the OpenBLAS library
that numpy loaded, found in ``/proc/self/maps`` on Linux). Nothing here runs on import.
"""

from __future__ import annotations

import ctypes
from collections.abc import Iterator
from contextlib import contextmanager

_SET_NAMES = ("openblas_set_num_threads", "scipy_openblas_set_num_threads64_", "scipy_openblas_set_num_threads")
_GET_NAMES = ("openblas_get_num_threads", "scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads")


def _openblas_libs() -> list[ctypes.CDLL]:
    import numpy  # noqa: F401  (loads numpy's BLAS)

    try:
        with open("/proc/self/maps") as fh:
            paths = sorted({ln.split()[-1] for ln in fh if "openblas" in ln.lower() and ln.split()[-1].startswith("/")})
    except OSError:
        return []
    libs = []
    for p in paths:
        try:
            libs.append(ctypes.CDLL(p))
        except OSError:
            continue
    return libs


def _fn(lib: ctypes.CDLL, names: tuple[str, ...]):  # type: ignore[no-untyped-def]
    for n in names:
        if hasattr(lib, n):
            return getattr(lib, n)
    return None


def blas_threads() -> int | None:
    """Threads of numpy's OpenBLAS pool, or None when it cannot be found."""
    for lib in _openblas_libs():
        get = _fn(lib, _GET_NAMES)
        if get is not None:
            return int(get())
    return None


def set_blas_threads(n: int) -> int | None:
    """Set numpy's BLAS pool to ``n`` threads; returns the previous count (None when no BLAS pool could be
    found and nothing was changed)."""
    if n < 1:
        raise ValueError(f"set_blas_threads: n must be >= 1, got {n}")
    try:
        from threadpoolctl import threadpool_info, threadpool_limits  # type: ignore[import-not-found]
    except ImportError:
        prev = blas_threads()
        done = False
        for lib in _openblas_libs():
            fn = _fn(lib, _SET_NAMES)
            if fn is not None:
                fn(int(n))
                done = True
        return prev if done else None
    infos = [i for i in threadpool_info() if i.get("user_api") == "blas"]
    prev_tp = int(infos[0]["num_threads"]) if infos else None
    threadpool_limits(limits=int(n), user_api="blas")
    return prev_tp


@contextmanager
def blas_thread_limit(n: int = 1) -> Iterator[None]:
    """Context manager: numpy's BLAS pool at ``n`` threads inside, restored after."""
    prev = set_blas_threads(n)
    try:
        yield
    finally:
        if prev is not None:
            set_blas_threads(prev)
