"""One BLAS thread inside a look-ahead decision (and the simulator's run), restored after."""

from __future__ import annotations

import numpy as np
import pytest
from threadpoolctl import threadpool_info, threadpool_limits

from auvsampler.blas_threads import one_blas_thread


def _blas_threads() -> list[int]:
    return [lib["num_threads"] for lib in threadpool_info() if lib["user_api"] == "blas"]


@pytest.fixture
def two_threads():
    if not _blas_threads():
        pytest.skip("no BLAS library that threadpoolctl can limit")
    with threadpool_limits(limits=2, user_api="blas"):
        yield


def test_one_thread_inside_the_block_and_the_pools_restored_after(two_threads) -> None:
    before = _blas_threads()
    assert max(before) == 2
    with one_blas_thread():
        assert _blas_threads() == [1] * len(before)
        np.ones((50, 50)) @ np.ones((50, 50))
    assert _blas_threads() == before
    with one_blas_thread():  # the libraries kept from the first block limit the same
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before


def test_nested_blocks_restore_the_outer_limit(two_threads) -> None:
    before = _blas_threads()
    with one_blas_thread():
        with one_blas_thread():
            assert _blas_threads() == [1] * len(before)
        assert _blas_threads() == [1] * len(before)
    assert _blas_threads() == before
