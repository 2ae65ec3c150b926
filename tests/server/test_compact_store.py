"""Compact run files: every float column within its documented bound, a 50 s
four-link run under 3 MB, the checksum still verified on read."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from declab.experiment import run_experiment
from declab.spec import load_spec
from declab.store.runs import PRECISION_BITS, DamagedRunError, RunStore, compact_frame

REPO = Path(__file__).resolve().parents[2]
RUN = "run_" + "c" * 32


def test_each_column_is_within_its_bound_and_exact_columns_stay_exact() -> None:
    rng = np.random.default_rng(3)
    frame = pd.DataFrame(
        {
            "time": np.arange(1000) * 1e-3,
            "angle": 0.05 * np.sin(np.arange(1000) * 0.01) + 1e-6 * rng.standard_normal(1000),
            "torque": 37.0 * rng.standard_normal(1000),
            "zeros": np.zeros(1000),
            "gaps": np.r_[np.nan, np.inf, -np.inf, rng.standard_normal(997)],
            "count": np.arange(1000, dtype=np.int64),
        }
    )
    compact, steps = compact_frame(frame)
    assert compact["time"].equals(frame["time"]) and compact["count"].equals(frame["count"])
    assert steps["zeros"] == 0.0 and (compact["zeros"] == 0).all()
    for name in ("angle", "torque", "gaps"):
        x = frame[name].to_numpy()
        finite = np.isfinite(x)
        peak = np.abs(x[finite]).max()
        error = np.abs(compact[name].to_numpy(np.float64)[finite] - x[finite])
        assert steps[name] <= peak * 2.0 ** (1 - PRECISION_BITS)
        assert error.max() <= steps[name] / 2 < peak * 2.0**-PRECISION_BITS
        # the grid value is what float32 holds: no second rounding
        on_grid = compact[name].to_numpy(np.float64)[finite] / steps[name]
        assert np.array_equal(on_grid, np.round(on_grid))
    assert math.isnan(compact["gaps"].iloc[0]) and compact["gaps"].iloc[1] == np.inf


def test_a_fifty_second_four_link_run_takes_under_three_megabytes(tmp_path: Path) -> None:
    trial = run_experiment(load_spec(REPO / "experiments" / "paper_fig3_tilt.toml"))
    assert len(trial.data) == 50_000
    store = RunStore(tmp_path, precision="compact")
    stored = store.write_checked(RUN, "support_tilt_sine", trial.data, {"note": "fig3"})
    assert stored.size <= 3_000_000, stored.size
    back = store.read_frame(stored.path, checksum=stored.sha256)
    steps = store.read_metadata(stored.path)["precision"]["step"]
    assert list(back.columns) == list(trial.data.columns)
    assert (back.dtypes == np.float64).all()
    assert back["time"].equals(trial.data["time"])
    for name, step in steps.items():
        error = np.abs(back[name].to_numpy() - trial.data[name].to_numpy())
        assert error.max() <= step / 2, name
    raw = bytearray((tmp_path / stored.path).read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    (tmp_path / stored.path).write_bytes(bytes(raw))
    with pytest.raises(DamagedRunError):
        store.read_frame(stored.path, checksum=stored.sha256)
