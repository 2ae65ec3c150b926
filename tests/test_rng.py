"""The loop's Gaussian generator: the normal distribution (body and tails),
independence, seeding, and the same numbers interpreted and compiled."""

from __future__ import annotations

import math

import numpy as np
from numba import njit
from scipy import stats

from declab import rng
from declab.rng import ZIGGURAT_F, ZIGGURAT_R, ZIGGURAT_V, ZIGGURAT_X, seed_state, wrapping


@njit(cache=False)
def _draw(state: np.ndarray, out: np.ndarray, row: int) -> None:
    """Draw ``out`` in rows of ``row`` numbers, as the loop draws a step's noise."""
    buf = np.empty(row)
    for k in range(0, out.size, row):
        rng.standard_normals(state, buf)
        out[k : k + row] = buf


def _sample(seed: int, size: int, row: int = 13) -> np.ndarray:
    out = np.empty(size)
    _draw(seed_state(seed), out, row)
    return out


def test_layers_have_equal_area_and_close_at_zero() -> None:
    x, f = ZIGGURAT_X, ZIGGURAT_F
    assert x[1] == ZIGGURAT_R and x[256] == 0.0 and np.all(np.diff(x) < 0)
    areas = x[1:256] * (f[2:257] - f[1:256])  # layers 1 .. 255: width x_i, heights f(x_i)..f(x_i+1)
    np.testing.assert_allclose(areas, ZIGGURAT_V, rtol=1e-8)
    # The base layer: the rectangle under the density up to R plus the tail.
    tail = math.sqrt(math.pi / 2) * math.erfc(ZIGGURAT_R / math.sqrt(2))
    assert abs(ZIGGURAT_R * f[1] + tail - ZIGGURAT_V) < 1e-8 * ZIGGURAT_V


def test_draws_are_standard_normal_in_body_and_tails() -> None:
    z = _sample(1, 13 * 200_000)
    assert abs(z.mean()) < 4 / math.sqrt(z.size)
    assert abs(z.var() - 1.0) < 4 * math.sqrt(2 / z.size)
    assert stats.kstest(z, "norm").pvalue > 1e-3
    # The tail method beyond R and the wedges: tail frequencies within 5 sigma.
    for edge in (1.0, 2.0, ZIGGURAT_R, 4.0):
        p = 2 * stats.norm.sf(edge)
        observed = np.mean(np.abs(z) > edge)
        assert abs(observed - p) < 5 * math.sqrt(p * (1 - p) / z.size), edge
    assert abs(stats.skew(z)) < 0.01 and abs(stats.kurtosis(z)) < 0.02


def test_successive_draws_and_channels_are_uncorrelated() -> None:
    z = _sample(2, 13 * 50_000).reshape(-1, 13)
    c = np.corrcoef(z.T)
    off = c[~np.eye(13, dtype=bool)]
    assert np.max(np.abs(off)) < 0.03
    lag = np.corrcoef(z[:-1, 0], z[1:, 0])[0, 1]
    assert abs(lag) < 0.02


def test_seeds_reproduce_and_differ() -> None:
    assert np.array_equal(_sample(5, 1040), _sample(5, 1040))
    assert not np.array_equal(_sample(5, 1040), _sample(6, 1040))
    assert seed_state(0).dtype == np.uint64 and seed_state(0).any()


def test_interpreted_gives_the_compiled_numbers() -> None:
    compiled = _sample(7, 13 * 400)
    state, buf = seed_state(7), np.empty(13)
    interpreted = []
    with wrapping():
        for _ in range(400):
            rng.standard_normals(state, buf)  # plain Python outside numba
            interpreted.append(buf.copy())
    assert np.array_equal(np.concatenate(interpreted), compiled)
