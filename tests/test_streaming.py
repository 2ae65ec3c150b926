"""Streaming stores: the same values as ordinary stores, compiled and interpreted."""

from __future__ import annotations

import numpy as np
from numba import njit

from declab.streaming import stream_fence, stream_store


@njit(cache=False)
def _copy(src: np.ndarray, dst: np.ndarray, rows: np.ndarray) -> None:
    for r in range(rows.shape[0]):
        row = dst[rows[r]]
        for i in range(src.shape[1]):
            stream_store(row, i, src[r, i])
    stream_fence()


def test_streaming_stores_write_the_values() -> None:
    src = np.random.default_rng(0).standard_normal((5, 1000))
    dst = np.zeros((9, 1000))
    rows = np.array([8, 0, 3, 4, 1])
    _copy(src, dst, rows)
    np.testing.assert_array_equal(dst[rows], src)
    assert not dst[[2, 5, 6, 7]].any()  # no other row touched
    plain = np.zeros(3)
    stream_store(plain, 1, 2.5)  # interpreted: an ordinary store
    stream_fence()
    assert plain.tolist() == [0.0, 2.5, 0.0]
