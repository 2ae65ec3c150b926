"""Pseudo-random ternary sequence (PRTS) support tilt and translation.

Posture labs (Peterka 2002; the Freiburg group of Mergner and Hettich) identify
the balance controller with a PRTS: a periodic, broadband, yet deterministic
stimulus. The ternary sequence is the platform *velocity* (one of -v, 0, +v for
each state of duration ``state_duration``); its integral, a piecewise linear
position, is the commanded platform tilt (rad) or translation (m). Because the
velocity has zero mean over a cycle, the position returns to its start value at
the end of every cycle, so cycles can be repeated and averaged.

The sequence is a maximal-length ternary m-sequence from a linear feedback shift
register over GF(3), mapped 0, 1, 2 -> 0, +1, -1. For an m-sequence of length
``N = 3**n - 1`` the second half is the negated first half (the primitive element
raised to ``N/2`` is -1 in GF(3**n)), so this mapping is inherently of the
"inverse-repeat" kind: the velocity (and the position minus its mean) is
antiperiodic over half a cycle and has power only at the *odd* harmonics of
``1 / period``; even harmonics are exactly zero. The discrete velocity sequence
has a flat line spectrum: ``|DFT_k| = sqrt(4 * 3**(n - 1))`` at every odd ``k``.
"""

from __future__ import annotations

from abc import abstractmethod

import numpy as np
from numpy.typing import ArrayLike, NDArray

from declab.errors import ParameterError, check_range
from declab.protocols.base import Stimulus, StimulusProfile

__all__ = [
    "PRTS_POLYNOMIALS",
    "PrtsSupportTilt",
    "PrtsSupportTranslation",
    "prts_sequence",
]

FloatArray = NDArray[np.float64]

#: Primitive polynomials over GF(3) that generate the supported sequences, by
#: register length n: ``x^4 + x + 2`` (80 states) and ``x^5 + 2x + 1`` (242
#: states). Coefficients are listed from ``x^0`` upwards, leading 1 included.
PRTS_POLYNOMIALS: dict[int, tuple[int, ...]] = {
    4: (2, 1, 0, 0, 1),
    5: (1, 2, 0, 0, 0, 1),
}

_STATES_TO_DEGREE = {3**n - 1: n for n in PRTS_POLYNOMIALS}

#: GF(3) symbol -> velocity level.
_LEVELS = np.array([0.0, 1.0, -1.0])


def prts_sequence(n_states: int) -> NDArray[np.int64]:
    """One cycle of the ternary m-sequence, values in {-1, 0, +1}.

    The register of length ``n`` (``n_states = 3**n - 1``) starts at
    ``(0, ..., 0, 1)`` and runs the recurrence of the primitive polynomial
    ``p(x) = x^n + c_{n-1} x^{n-1} + ... + c_0`` (:data:`PRTS_POLYNOMIALS`):
    ``s[k + n] = -(c_0 s[k] + ... + c_{n-1} s[k + n - 1]) mod 3``. Symbols are
    mapped 0, 1, 2 -> 0, +1, -1.

    Args:
        n_states: Sequence length, 80 (``3**4 - 1``) or 242 (``3**5 - 1``).

    Returns:
        Integer array of shape ``(n_states,)``; zero sum, and the second half is
        the negated first half.
    """
    if n_states not in _STATES_TO_DEGREE:
        allowed = " or ".join(str(k) for k in sorted(_STATES_TO_DEGREE))
        raise ParameterError("n_states", n_states, allowed)
    n = _STATES_TO_DEGREE[n_states]
    poly = PRTS_POLYNOMIALS[n]
    feedback = [(-c) % 3 for c in poly[:n]]  # s[k+n] = sum feedback[i] * s[k+i]
    symbols = [0] * (n - 1) + [1]
    for k in range(n_states - n):
        symbols.append(sum(f * s for f, s in zip(feedback, symbols[k : k + n], strict=True)) % 3)
    return np.array([0, 1, -1], dtype=np.int64)[np.array(symbols, dtype=np.int64)]


def _centred_rotation(velocity: NDArray[np.int64]) -> NDArray[np.int64]:
    """Rotate the sequence so the position range is as symmetric about 0 as possible.

    Any cyclic rotation of an m-sequence is the same m-sequence (another register
    seed), so this keeps all spectral properties; it only chooses where in the
    cycle the platform starts, here near the middle of its excursion, so that a
    trial starting from the neutral position moves about +-peak_to_peak/2.
    """
    best, best_score = 0, np.inf
    for r in range(velocity.size):
        knots = np.concatenate(([0], np.cumsum(np.roll(velocity, -r))))
        score = abs(int(knots.max()) + int(knots.min()))
        if score < best_score:
            best, best_score = r, score
    return np.roll(velocity, -best)


class _PrtsStimulus(Stimulus):
    """Shared PRTS machinery: a piecewise linear position from a velocity sequence.

    Subclasses decide which channel of the :class:`StimulusProfile` carries the
    position (:meth:`_profile`).
    """

    def __init__(
        self,
        peak_to_peak: float,
        n_states: int,
        state_duration: float,
        cycles: int,
        start: float,
    ) -> None:
        self.peak_to_peak = check_range("peak_to_peak", peak_to_peak, 0.0, lo_open=True)
        if isinstance(n_states, bool) or n_states not in _STATES_TO_DEGREE:
            allowed = " or ".join(str(k) for k in sorted(_STATES_TO_DEGREE))
            raise ParameterError("n_states", n_states, allowed)
        self.n_states = int(n_states)
        self.state_duration = check_range("state_duration", state_duration, 0.0, lo_open=True)
        if isinstance(cycles, bool) or not isinstance(cycles, (int, np.integer)) or cycles < 1:
            raise ParameterError("cycles", cycles, "an integer >= 1")
        self.cycles = int(cycles)
        self.start = check_range("start", start, 0.0)
        velocity = _centred_rotation(prts_sequence(self.n_states))
        knots = np.concatenate(([0.0], np.cumsum(velocity, dtype=float)))
        scale = self.peak_to_peak / float(knots.max() - knots.min())
        #: Position at the state boundaries of one cycle, shape ``(n_states + 1,)``.
        self._knot_position: FloatArray = knots * scale
        self._knot_time: FloatArray = np.arange(self.n_states + 1, dtype=float) * float(
            self.state_duration
        )

    @property
    def period(self) -> float:
        """Duration of one PRTS cycle, s (``n_states * state_duration``)."""
        return self.n_states * self.state_duration

    @property
    def end(self) -> float:
        """Time at which the last cycle ends, s; the position holds its start value after."""
        return self.start + self.cycles * self.period

    @property
    def velocity_amplitude(self) -> float:
        """Magnitude of the platform velocity in the non-zero states (rad/s or m/s)."""
        return float(np.max(np.abs(np.diff(self._knot_position)))) / self.state_duration

    def frequencies(self, max_frequency: float | None = None) -> FloatArray:
        """The stimulus frequency lines that carry power, Hz.

        These are the odd multiples ``k / period`` (k = 1, 3, 5, ...) below the
        state rate ``1 / state_duration``; even multiples carry none.

        Args:
            max_frequency: Optional upper limit, Hz (inclusive).

        Returns:
            Shape ``(F,)``, ascending.
        """
        f: FloatArray = np.arange(1, self.n_states, 2, dtype=float) / self.period
        if max_frequency is not None:
            f = f[f <= check_range("max_frequency", max_frequency, 0.0, lo_open=True) + 1e-12]
        return f

    def position(self, time: ArrayLike) -> FloatArray:
        """The PRTS position at ``time`` (s, shape ``(T,)``), rad or m, shape ``(T,)``.

        Zero before :attr:`start`; piecewise linear during the cycles; zero (the
        start value, reached again at the end of each cycle) after :attr:`end`.
        """
        t = np.asarray(time, dtype=float)
        tau = np.clip(t - self.start, 0.0, self.cycles * self.period)
        phase = np.mod(tau, self.period)
        return np.interp(phase, self._knot_time, self._knot_position)

    @abstractmethod
    def _profile(self, time: FloatArray, position: FloatArray) -> StimulusProfile:
        """Put ``position`` (shape ``(T,)``) on this stimulus's channel."""

    def sample(self, time: FloatArray) -> StimulusProfile:
        t = np.asarray(time, dtype=float)
        return self._profile(t, self.position(t))


class PrtsSupportTilt(_PrtsStimulus):
    """PRTS support tilt (rad, toes down positive).

    Args:
        peak_to_peak: Max minus min tilt over a cycle, rad (> 0).
        n_states: Sequence length, 80 or 242.
        state_duration: Duration of one state, s (> 0); the period is
            ``n_states * state_duration`` (20 s for the defaults).
        cycles: Number of repeated cycles (>= 1).
        start: Onset, s (>= 0).
    """

    kind = "support_tilt_prts"

    def __init__(
        self,
        peak_to_peak: float,
        n_states: int = 80,
        state_duration: float = 0.25,
        cycles: int = 6,
        start: float = 0.0,
    ) -> None:
        super().__init__(peak_to_peak, n_states, state_duration, cycles, start)

    def _profile(self, time: FloatArray, position: FloatArray) -> StimulusProfile:
        profile = StimulusProfile.zeros(time)
        profile.support_tilt = position
        return profile


class PrtsSupportTranslation(_PrtsStimulus):
    """PRTS support translation (m, forward positive).

    Args:
        peak_to_peak: Max minus min position over a cycle, m (> 0).
        n_states: Sequence length, 80 or 242.
        state_duration: Duration of one state, s (> 0); the period is
            ``n_states * state_duration`` (60.5 s for the defaults).
        cycles: Number of repeated cycles (>= 1).
        start: Onset, s (>= 0).
    """

    kind = "support_translation_prts"

    def __init__(
        self,
        peak_to_peak: float,
        n_states: int = 242,
        state_duration: float = 0.25,
        cycles: int = 2,
        start: float = 0.0,
    ) -> None:
        super().__init__(peak_to_peak, n_states, state_duration, cycles, start)

    def _profile(self, time: FloatArray, position: FloatArray) -> StimulusProfile:
        profile = StimulusProfile.zeros(time)
        profile.support_translation = position
        return profile
