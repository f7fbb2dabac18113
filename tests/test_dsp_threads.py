"""BLAS thread control (skips where numpy's BLAS is not an OpenBLAS that can be found)."""

from __future__ import annotations

import numpy as np
import pytest

from radareye.dsp.threads import blas_thread_limit, blas_threads, set_blas_threads


def test_limit_and_restore():
    before = blas_threads()
    if before is None:
        pytest.skip("no OpenBLAS pool found in this process")
    with blas_thread_limit(1):
        assert blas_threads() == 1
        a = np.ones((64, 64), np.complex64)
        assert np.allclose(a @ a, 64)
    assert blas_threads() == before
    with pytest.raises(ValueError):
        set_blas_threads(0)
