"""Report figures are written as valid PNG files of the expected size."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from declab.analysis import (
    FrequencyResponse,
    bin_frf,
    bode_plot,
    frequency_response,
    load_reference,
    trace_plot,
)
from declab.errors import ParameterError
from declab.protocols.prts import PrtsSupportTilt
from declab.units import deg

PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"


def _png_size(path: Path) -> tuple[int, int]:
    data = path.read_bytes()
    assert data[:8] == PNG_SIGNATURE
    assert data[12:16] == b"IHDR"
    width, height = struct.unpack(">II", data[16:24])
    assert data[-8:-4] == b"IEND"
    return width, height


def _trial_frf(lag: float) -> FrequencyResponse:
    stim = PrtsSupportTilt(deg(1.0), cycles=4)
    t = np.arange(0.0, stim.end, 0.01)
    u = stim.sample(t).support_tilt
    rng = np.random.default_rng(3)
    # A discrete first-order lag y[n] = a y[n-1] + (1 - a) * 2 u[n], plus noise.
    a = np.exp(-0.01 / lag)
    y = np.zeros_like(u)
    for n in range(1, u.size):
        y[n] = a * y[n - 1] + (1 - a) * 2.0 * u[n]
    y += rng.normal(0.0, 0.05 * np.std(y), y.size)
    return bin_frf(frequency_response(t, u, y, stim.period))


def test_bode_png_with_trials_and_reference(tmp_path: Path) -> None:
    frfs = {"trial A (trunk)": _trial_frf(0.2), "trial B (trunk)": _trial_frf(0.5)}
    ref = load_reference()
    out = bode_plot(
        frfs,
        reference=[ref["trunk"], ref["leg"]],
        path=tmp_path / "figs" / "bode.png",
        title="Trunk in space per support tilt",
        gain_unit="deg/deg",
        show_coherence=True,
    )
    assert out == tmp_path / "figs" / "bode.png"
    width, height = _png_size(out)
    assert (width, height) == (1125, 1200)  # 7.5 x 8.0 in at 150 dpi
    assert out.stat().st_size > 20_000


def test_bode_png_reference_only(tmp_path: Path) -> None:
    out = bode_plot({}, reference=load_reference(), path=tmp_path / "ref.png")
    width, height = _png_size(out)
    assert width == 1125 and height > 600


def test_trace_png(tmp_path: Path) -> None:
    t = np.arange(0.0, 5.0, 0.01)
    data = pd.DataFrame(
        {"time": t, "com_angle": deg(1.0) * np.sin(t), "cop_x": 0.02 * np.cos(t), "hip_torque": t}
    )
    out = trace_plot(data, ["com_angle", "cop_x", "hip_torque"], tmp_path / "trace.png")
    width, height = _png_size(out)
    assert width == 1200 and height > 400
    with pytest.raises(ParameterError):
        trace_plot(data, ["nope"], tmp_path / "x.png")
