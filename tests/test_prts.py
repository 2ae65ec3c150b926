"""PRTS stimulus: sequence properties, line spectrum and the sampled position."""

from __future__ import annotations

import numpy as np
import pytest

from declab.errors import ParameterError
from declab.protocols.base import StimulusProfile
from declab.protocols.prts import (
    PRTS_POLYNOMIALS,
    PrtsSupportTilt,
    PrtsSupportTranslation,
    prts_sequence,
)
from declab.units import deg

DEGREE = {80: 4, 242: 5}


def _register_period(poly: tuple[int, ...]) -> int:
    """Steps until a GF(3) shift register with characteristic polynomial ``poly`` repeats."""
    n = len(poly) - 1
    feedback = [(-c) % 3 for c in poly[:n]]
    start = (0,) * (n - 1) + (1,)
    state = start
    for step in range(1, 3**n + 1):
        new = sum(f * s for f, s in zip(feedback, state, strict=True)) % 3
        state = (*state[1:], new)
        if state == start:
            return step
    return -1


@pytest.mark.parametrize("n_states", [80, 242])
def test_sequence_has_n_states_ternary_values(n_states: int) -> None:
    x = prts_sequence(n_states)
    assert x.shape == (n_states,)
    assert set(np.unique(x).tolist()) == {-1, 0, 1}
    n = DEGREE[n_states]
    # An m-sequence of length 3^n - 1 holds each non-zero symbol 3^(n-1) times.
    assert np.count_nonzero(x == 1) == 3 ** (n - 1)
    assert np.count_nonzero(x == -1) == 3 ** (n - 1)


@pytest.mark.parametrize("n", [4, 5])
def test_polynomial_is_primitive_register_period_is_maximal(n: int) -> None:
    assert _register_period(PRTS_POLYNOMIALS[n]) == 3**n - 1


@pytest.mark.parametrize("n_states", [80, 242])
def test_sequence_follows_its_recurrence_and_has_full_period(n_states: int) -> None:
    x = prts_sequence(n_states)
    poly = PRTS_POLYNOMIALS[DEGREE[n_states]]
    n = len(poly) - 1
    symbols = np.where(x < 0, 2, x)  # back to GF(3): -1 -> 2
    cyc = np.concatenate([symbols, symbols[:n]])
    for k in range(n_states):
        assert sum(int(poly[i]) * int(cyc[k + i]) for i in range(n + 1)) % 3 == 0
    for d in range(1, n_states):
        if n_states % d == 0:
            assert not np.array_equal(np.roll(x, d), x), f"shorter period {d}"


@pytest.mark.parametrize("n_states", [80, 242])
def test_velocity_zero_mean_and_inverse_repeat(n_states: int) -> None:
    x = prts_sequence(n_states)
    assert x.sum() == 0
    np.testing.assert_array_equal(x[n_states // 2 :], -x[: n_states // 2])


@pytest.mark.parametrize("n_states", [80, 242])
def test_sequence_line_spectrum_flat_at_odd_zero_at_even(n_states: int) -> None:
    x = prts_sequence(n_states).astype(float)
    power = np.abs(np.fft.fft(x)) ** 2
    n = DEGREE[n_states]
    # Parseval with N/2 equal odd lines: |X_k|^2 = 4 * 3^(n-1) at every odd k.
    np.testing.assert_allclose(power[1::2], 4 * 3 ** (n - 1), rtol=1e-12)
    assert np.max(power[0::2]) < 1e-20 * power[1]


def test_position_spectrum_matches_integrated_zoh_sequence() -> None:
    """Fourier coefficients of the sampled position vs the closed form.

    Velocity: amplitude A times the sequence, held for each state (duration d).
    Coefficient k of the position over one period T = N d:
    |c_k| = A |X_k| |sinc(k / N)| T / (2 pi k N), X_k the DFT of the sequence.
    """
    ptp, n_states, d = deg(1.0), 80, 0.25
    stim = PrtsSupportTilt(ptp, n_states=n_states, state_duration=d, cycles=1)
    x = prts_sequence(n_states)
    walk = np.concatenate([[0], np.cumsum(x)])
    amplitude = ptp / (d * (walk.max() - walk.min()))
    m = n_states * 100
    t = np.arange(m) * (stim.period / m)
    c = np.fft.fft(stim.position(t)) / m
    k = np.arange(1, 60)  # up to 2.95 Hz
    expected = (
        amplitude * np.abs(np.fft.fft(x))[k] * np.abs(np.sinc(k / n_states)) * stim.period
    ) / (2 * np.pi * k * n_states)
    odd = k % 2 == 1
    np.testing.assert_allclose(np.abs(c[k[odd]]), expected[odd], rtol=1e-3)
    assert np.max(np.abs(c[k[~odd]])) < 1e-12 * np.abs(c[1])


@pytest.mark.parametrize("cls", [PrtsSupportTilt, PrtsSupportTranslation])
def test_peak_to_peak_and_return_to_start(cls: type[PrtsSupportTilt]) -> None:
    stim = cls(0.04, n_states=80, state_duration=0.25, cycles=3, start=2.0)
    knots = stim.start + np.arange(80 * 3 + 1) * stim.state_duration
    t = np.union1d(np.arange(0.0, stim.end + 5.0, 0.01), knots)
    pos = stim.position(t)
    one_cycle = (t >= stim.start) & (t <= stim.start + stim.period)
    assert pos[one_cycle].max() - pos[one_cycle].min() == pytest.approx(0.04, rel=1e-12)
    assert np.all(pos[t <= stim.start] == 0.0)
    cycle_ends = stim.start + stim.period * np.arange(stim.cycles + 1)
    np.testing.assert_allclose(stim.position(cycle_ends), 0.0, atol=1e-15)
    assert np.all(np.abs(pos[t >= stim.end]) < 1e-15)  # holds the start value
    inside = t[(t >= stim.start) & (t + stim.period <= stim.end)]
    np.testing.assert_allclose(stim.position(inside + stim.period), stim.position(inside))


def test_velocity_levels_are_ternary() -> None:
    stim = PrtsSupportTilt(deg(2.0), cycles=1)
    v = np.diff(stim.position(np.arange(81) * 0.25)) / 0.25
    levels = np.unique(np.round(v / stim.velocity_amplitude, 12))
    np.testing.assert_array_equal(levels, [-1.0, 0.0, 1.0])


def test_channels_defaults_and_sum() -> None:
    tilt = PrtsSupportTilt(deg(1.0))
    trans = PrtsSupportTranslation(0.05)
    assert tilt.kind == "support_tilt_prts" and tilt.period == pytest.approx(20.0)
    assert trans.kind == "support_translation_prts" and trans.period == pytest.approx(60.5)
    assert (trans.n_states, trans.cycles) == (242, 2)
    t = np.arange(0.0, 130.0, 0.01)
    p_tilt, p_trans = tilt.sample(t), trans.sample(t)
    assert isinstance(p_tilt, StimulusProfile)
    assert np.all(p_tilt.support_translation == 0) and np.all(p_trans.support_tilt == 0)
    both = (tilt + trans).sample(t)
    np.testing.assert_array_equal(both.support_tilt, p_tilt.support_tilt)
    np.testing.assert_array_equal(both.support_translation, p_trans.support_translation)
    assert tilt.describe()["peak_to_peak"] == pytest.approx(deg(1.0))


def test_frequencies_are_odd_multiples_of_the_fundamental() -> None:
    f = PrtsSupportTilt(deg(1.0)).frequencies(max_frequency=2.5)
    np.testing.assert_allclose(f, (2 * np.arange(25) + 1) * 0.05)


@pytest.mark.parametrize(
    ("kwargs", "field"),
    [
        ({"peak_to_peak": 0.0}, "peak_to_peak"),
        ({"peak_to_peak": 0.1, "n_states": 81}, "n_states"),
        ({"peak_to_peak": 0.1, "state_duration": -0.1}, "state_duration"),
        ({"peak_to_peak": 0.1, "cycles": 0}, "cycles"),
        ({"peak_to_peak": 0.1, "start": -1.0}, "start"),
    ],
)
def test_bad_parameters_name_the_field(kwargs: dict[str, float], field: str) -> None:
    with pytest.raises(ParameterError) as err:
        PrtsSupportTilt(**kwargs)  # type: ignore[arg-type]
    assert err.value.field == field


def test_prts_sequence_rejects_other_lengths() -> None:
    with pytest.raises(ParameterError, match="80 or 242"):
        prts_sequence(26)
