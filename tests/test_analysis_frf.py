"""FRF estimation from PRTS trials against linear systems with known transfer functions."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import pytest
from numpy.typing import NDArray
from scipy import signal

from declab.analysis.frf import (
    LAB_FREQUENCIES_HZ,
    FrequencyResponse,
    bin_frf,
    common_window,
    frequency_response,
)
from declab.errors import ParameterError
from declab.protocols.prts import PrtsSupportTilt, PrtsSupportTranslation, prts_sequence
from declab.units import deg

DT = 0.01  # s; PRTS knots (0.25 s, 0.125 s) and delays lie on this grid
Array = NDArray[np.float64]
Frf = Callable[[Array], NDArray[np.complex128]]
#: (continuous system, its FRF H(f), its delay in s)
System = tuple[signal.lti, Frf, float]
#: (stimulus, time, tilt, response, true FRF)
TiltTrial = tuple[PrtsSupportTilt, Array, Array, Array, Frf]


def second_order(wn: float, zeta: float, delay: float) -> System:
    """An oscillator ``wn^2 / (s^2 + 2 zeta wn s + wn^2) exp(-s delay)``: (lti, H(f))."""
    sys = signal.lti([wn**2], [1.0, 2 * zeta * wn, wn**2])

    def h(f: Array) -> NDArray[np.complex128]:
        s = 2j * np.pi * np.asarray(f)
        return wn**2 / (s**2 + 2 * zeta * wn * s + wn**2) * np.exp(-s * delay)

    return sys, h, delay


def first_order(tau: float, gain: float, delay: float) -> System:
    """A lag ``gain / (tau s + 1) exp(-s delay)``: (lti, H(f))."""
    sys = signal.lti([gain], [tau, 1.0])

    def h(f: Array) -> NDArray[np.complex128]:
        s = 2j * np.pi * np.asarray(f)
        return gain / (tau * s + 1) * np.exp(-s * delay)

    return sys, h, delay


def simulate(system: System, t: Array, u: Array) -> Array:
    """Exact response: the piecewise linear input is linear between samples (lsim's
    first-order hold), the delay is a whole number of samples."""
    sys, _, delay = system
    d = round(delay / DT)
    ud = np.concatenate([np.zeros(d), u[: u.size - d]]) if d else u
    _, y, _ = signal.lsim(sys, ud, t)
    return np.asarray(y, dtype=float)


@pytest.fixture(scope="module")
def tilt_trial() -> TiltTrial:
    stim = PrtsSupportTilt(deg(1.0), n_states=80, state_duration=0.25, cycles=6)
    t = np.arange(0.0, stim.end, DT)
    u = stim.sample(t).support_tilt
    system = second_order(2 * np.pi * 0.8, 0.35, 0.12)
    return stim, t, u, simulate(system, t, u), system[1]


def test_recovers_known_system_at_stimulus_lines(tilt_trial: TiltTrial) -> None:
    stim, t, u, y, h = tilt_trial
    frf = frequency_response(t, u, y, stim.period, discard_cycles=1)
    assert frf.n_cycles == 5
    band = frf.frequencies <= 2.5
    f = frf.frequencies[band]
    np.testing.assert_allclose(f, stim.frequencies(2.5), rtol=1e-12)  # the odd lines
    ratio = frf.frf[band] / h(f)
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01
    assert np.max(np.abs(np.angle(ratio, deg=True))) < 1.0
    assert np.min(frf.coherence[band]) > 0.999999
    np.testing.assert_allclose(frf.gain, np.abs(frf.frf))
    # Unwrapped phase follows the true continuous phase (no 360 deg jumps).
    true_phase = np.degrees(np.unwrap(np.angle(h(f))))
    assert np.max(np.abs(frf.phase_deg[band] - true_phase)) < 1.0


def test_even_harmonics_carry_no_power(tilt_trial: TiltTrial) -> None:
    stim, t, u, y, _ = tilt_trial
    odd = frequency_response(t, u, y, stim.period, frequencies=[0.05, 0.15, 0.25, 0.35])
    even = frequency_response(t, u, y, stim.period, frequencies=[0.1, 0.2, 0.3, 0.4])
    assert np.max(even.input_power) < 1e-20 * np.min(odd.input_power)
    kept = frequency_response(t, u, y, stim.period).frequencies * stim.period
    np.testing.assert_allclose(kept % 2, 1.0)  # only odd multiples are kept


def test_noise_lowers_coherence_and_bounds_cover_truth(tilt_trial: TiltTrial) -> None:
    stim, t, u, y, h = tilt_trial
    rng = np.random.default_rng(7)
    noisy = y + rng.normal(0.0, 0.3 * np.std(y), y.size)
    clean = frequency_response(t, u, y, stim.period)
    frf = frequency_response(t, u, noisy, stim.period)
    low = frf.frequencies <= 2.5
    assert np.mean(frf.coherence[low]) < 0.9 < np.mean(clean.coherence[low])
    # The Bendat & Piersol region is exact for a periodic input and Gaussian noise:
    # about 95 % of the lines hold the true FRF within the radius.
    radius = frf.gain_ci[1] - frf.gain
    covered = np.abs(frf.frf - h(frf.frequencies)) <= radius
    assert 0.85 <= np.mean(covered) <= 1.0
    assert np.all(frf.gain_ci[0] <= frf.gain) and np.all(frf.gain <= frf.gain_ci[1])
    assert np.all(frf.phase_ci_deg[0] <= frf.phase_deg)
    assert np.median(radius[low] / frf.gain[low]) < 0.5  # informative, not trivially wide


def test_binning_to_lab_frequencies(tilt_trial: TiltTrial) -> None:
    stim, t, u, y, h = tilt_trial
    binned = bin_frf(frequency_response(t, u, y, stim.period))
    np.testing.assert_allclose(binned.frequencies, LAB_FREQUENCIES_HZ, rtol=1e-12)
    np.testing.assert_array_equal(
        binned.n_averages, 5 * np.array([1, 1, 2, 2, 3, 4, 4, 4, 5, 5, 6])
    )
    # Expected: power-weighted mean of H over the lines of each band, weights from the
    # analytic PRTS position spectrum |c_k|^2 ~ sinc(k/N)^2 / k^2 (flat sequence spectrum).
    bands = [(1,), (3,), (5, 7), (7, 9), (9, 11, 13), (11, 13, 15, 17), (15, 17, 19, 21),
             (19, 21, 23, 25), (23, 25, 27, 29, 31), (31, 33, 35, 37, 39),
             (39, 41, 43, 45, 47, 49)]  # fmt: skip
    expected = []
    for ks in bands:
        k = np.array(ks, dtype=float)
        w = np.sinc(k / 80) ** 2 / k**2
        expected.append(np.sum(w * h(k / stim.period)) / np.sum(w))
    ratio = binned.frf / np.array(expected)
    assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01
    assert np.max(np.abs(np.angle(ratio, deg=True))) < 1.0


def test_two_simultaneous_stimuli_are_separated() -> None:
    """Tilt PRTS 80 x 0.25 s (20 s) with translation PRTS 80 x 0.125 s (10 s), as in the
    Freiburg lab: lines at odd multiples of 0.05 Hz and of 0.1 Hz never coincide."""
    tilt = PrtsSupportTilt(deg(1.0), n_states=80, state_duration=0.25, cycles=6)
    trans = PrtsSupportTranslation(0.03, n_states=80, state_duration=0.125, cycles=12)
    t = np.arange(0.0, tilt.end, DT)
    profile = (tilt + trans).sample(t)
    s_tilt = second_order(2 * np.pi * 0.6, 0.3, 0.1)
    s_trans = first_order(0.4, 5.0, 0.05)
    y = simulate(s_tilt, t, profile.support_tilt) + simulate(
        s_trans, t, profile.support_translation
    )
    window = common_window([tilt.period, trans.period])
    assert window == pytest.approx(20.0)
    for stim, u, h in (
        (tilt, profile.support_tilt, s_tilt[1]),
        (trans, profile.support_translation, s_trans[1]),
    ):
        frf = frequency_response(
            t, u, y, stim.period, discard_cycles=round(window / stim.period),
            window_cycles=round(window / stim.period),
        )  # fmt: skip
        band = frf.frequencies <= 2.5
        ratio = frf.frf[band] / h(frf.frequencies[band])
        assert np.max(np.abs(np.abs(ratio) - 1)) < 0.01, stim.kind
        assert np.max(np.abs(np.angle(ratio, deg=True))) < 1.0, stim.kind
        assert np.min(frf.coherence[band]) > 0.9999
    lines = frequency_response(t, profile.support_translation, y, trans.period, window_cycles=2)
    np.testing.assert_allclose((lines.frequencies / 0.1) % 2, 1.0)  # odd multiples of 0.1 Hz


def test_incommensurate_stimuli_need_a_long_window() -> None:
    # The default tilt (20 s) and translation (60.5 s) PRTS share a window only every
    # 2420 s: a 121 s trial cannot hold it.
    assert common_window([20.0, 60.5]) == pytest.approx(2420.0)
    t = np.arange(0.0, 121.0, DT)
    u = PrtsSupportTranslation(0.05).sample(t).support_translation
    with pytest.raises(ParameterError, match="whole cycles"):
        frequency_response(t, u, u, 60.5, window_cycles=40)


def test_single_cycle_gives_frf_without_statistics(tilt_trial: TiltTrial) -> None:
    stim, t, u, y, h = tilt_trial
    frf = frequency_response(t, u, y, stim.period, discard_cycles=1, cycles=2)
    assert frf.n_cycles == 1
    assert np.all(np.isnan(frf.coherence)) and np.all(np.isnan(frf.gain_ci))
    f = frf.frequencies[frf.frequencies <= 1.0]
    np.testing.assert_allclose(np.abs(frf.frf[: f.size] / h(f)), 1.0, atol=0.01)


def test_stimulus_start_aligns_the_cycles() -> None:
    stim = PrtsSupportTilt(deg(1.0), cycles=4, start=3.0)
    t = np.arange(0.0, stim.end + 2.0, DT)
    u = stim.sample(t).support_tilt
    system = first_order(0.3, 2.0, 0.0)
    y = simulate(system, t, u)
    frf = frequency_response(t, u, y, stim.period, start=stim.start, cycles=stim.cycles)
    assert frf.n_cycles == 3
    f = frf.frequencies[frf.frequencies <= 2.5]
    np.testing.assert_allclose(np.abs(frf.frf[: f.size] / system[1](f)), 1.0, atol=0.01)


def test_bin_with_custom_centres_uses_geometric_bands() -> None:
    f = np.array([0.1, 0.15, 0.2, 0.25, 0.4, 0.5, 0.6, 0.85])
    frf = FrequencyResponse.from_frf(f, np.array([100.0, 1, 2, 3, 4, 5, 6, 100]) + 0j)
    # Edges: sqrt(0.2 * 0.5) = 0.316 between the centres; outer ones mirrored:
    # 0.2^2 / 0.316 = 0.126 and 0.5^2 / 0.316 = 0.791, so 0.1 and 0.85 Hz fall outside.
    binned = bin_frf(frf, centers=[0.2, 0.5])
    np.testing.assert_allclose(binned.frequencies, [0.2, 0.5])
    np.testing.assert_allclose(binned.frf, [2.0, 5.0])  # means of (1, 2, 3) and (4, 5, 6)


def test_the_lab_sequence_has_80_states() -> None:
    assert prts_sequence(80).size * 0.25 == pytest.approx(20.0)


@pytest.mark.parametrize(
    ("case", "field"),
    [("uneven", "time"), ("period", "period"), ("short", "time"), ("offgrid", "frequencies")],
)
def test_bad_input_raises(case: str, field: str) -> None:
    t = np.arange(0.0, 60.0, DT)
    u = PrtsSupportTilt(deg(1.0), cycles=3).sample(t).support_tilt
    kwargs: dict[str, object] = {}
    period = 20.0
    if case == "uneven":
        t = t.copy()
        t[10] += 0.003
    elif case == "period":
        period = 20.005
    elif case == "short":
        kwargs["discard_cycles"] = 3
    else:
        kwargs["frequencies"] = [0.07]
    with pytest.raises(ParameterError) as err:
        frequency_response(t, u, u, period, **kwargs)  # type: ignore[arg-type]
    assert err.value.field == field
